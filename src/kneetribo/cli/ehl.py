"""``kneetribo ehl`` commands."""

import click


@click.group()
def ehl() -> None:
    """Stage 3: mixed-EHL line contact (steady and transient)."""
