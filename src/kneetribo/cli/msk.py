"""``kneetribo msk`` commands (work in progress)."""

import click


@click.group()
def msk() -> None:
    """Stage commands: msk."""
