"""Entry point of the ``kneetribo`` command line.

Each stage has its own sub-command group in its own module; this module only wires them
together and turns :class:`kneetribo.errors.InputError` into a one-line message with exit
code 2 (no traceback), as promised in the README.
"""

from __future__ import annotations

import sys

import click

from kneetribo import __version__
from kneetribo.cli.ehl import ehl
from kneetribo.cli.implant import implant
from kneetribo.cli.msk import msk
from kneetribo.errors import InputError


class _KneetriboGroup(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            click.echo(f"kneetribo: error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_KneetriboGroup)
@click.version_option(__version__, prog_name="kneetribo")
def cli() -> None:
    """kneetribo — gait → knee contact → mixed-EHL lubrication of a total knee replacement."""


cli.add_command(ehl)
cli.add_command(implant)
cli.add_command(msk)
