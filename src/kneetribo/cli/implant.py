"""``kneetribo implant`` commands (work in progress)."""

import click


@click.group()
def implant() -> None:
    """Stage commands: implant."""
