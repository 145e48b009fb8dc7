"""Entry point of the ``kneetribo`` command line.

Each stage has its own sub-command group in its own module; this module only wires them
together and owns the top-level error handling promised in the README: bad input
(:class:`kneetribo.errors.InputError`, and a ``ValueError`` that escaped a sub-command) is one
line and exit code 2; a solver that could not converge is one line and exit code 1; any other
exception is one line and exit code 1 with the traceback written to a log file whose path the
line gives. No traceback reaches the terminal. A reader that closes the pipe early
(``kneetribo ... | head -1``) ends the command quietly, as it ends any Unix tool.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

# The solvers factorise dense matrices of a few hundred rows, for which one BLAS thread is
# fastest, and a multithreaded OpenBLAS competing with other processes on a small machine is
# up to ~100x slower (measured on the 2-core CI machine). Must be set before NumPy loads;
# an explicit setting by the user wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import click

from kneetribo import __version__
from kneetribo.cli.calibrate import calibrate, sensitivity
from kneetribo.cli.data import data_group
from kneetribo.cli.ehl import ehl
from kneetribo.cli.grf import grf
from kneetribo.cli.implant import implant
from kneetribo.cli.msk import msk
from kneetribo.cli.run import run
from kneetribo.errors import ConvergenceError, InputError

#: Exit codes: 2 bad input (as click's own usage errors), 1 a failed computation, 130 Ctrl-C.
EXIT_INPUT = 2
EXIT_FAILURE = 1
EXIT_INTERRUPTED = 130
#: ... and 141 (128 + SIGPIPE, a tool's status when its reader closed the pipe early).
EXIT_BROKEN_PIPE = 141


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _write_traceback_log() -> Path:
    """Write the current exception's traceback to a log file; return its path.

    The folder is ``$KNEETRIBO_LOG_DIR`` if set, else the system's temporary folder, so that
    a read-only working directory does not lose the log.
    """
    folder = Path(os.environ.get("KNEETRIBO_LOG_DIR") or tempfile.gettempdir())
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"kneetribo-error-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    path.write_text(
        f"kneetribo {__version__}\ncommand: {' '.join(sys.argv)}\n\n{traceback.format_exc()}"
    )
    return path


def _silence_stdout() -> None:
    """Point stdout at the null device: its reader is gone, and the interpreter's last flush
    at exit would raise BrokenPipeError again (the Python docs' note on SIGPIPE, module
    ``signal``)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (a test runner's captured stdout)
        pass
    finally:
        os.close(devnull)


class _KneetriboGroup(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            result = super().invoke(ctx)
            sys.stdout.flush()  # here, so that a closed pipe is handled below, not at exit
            return result
        except BrokenPipeError:
            _silence_stdout()
            sys.exit(EXIT_BROKEN_PIPE)
        except click.UsageError as exc:
            # click's own form is three lines (usage, a hint, the error): keep one, the
            # error, which names the option and what was expected
            click.echo(f"kneetribo: error: {_one_line(exc.format_message())}", err=True)
            sys.exit(EXIT_INPUT)
        except (click.exceptions.Exit, click.ClickException, click.Abort, SystemExit):
            raise
        except InputError as exc:
            click.echo(f"kneetribo: error: {_one_line(exc)}", err=True)
            sys.exit(EXIT_INPUT)
        except KeyboardInterrupt:
            click.echo("kneetribo: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except ConvergenceError as exc:
            click.echo(f"kneetribo: did not converge: {_one_line(exc)}", err=True)
            sys.exit(EXIT_FAILURE)
        except ValueError as exc:
            # The physics and readers raise ValueError naming the offending quantity; a
            # sub-command that forgot to translate it still gives a one-line input error.
            log = _write_traceback_log()
            click.echo(f"kneetribo: error: {_one_line(exc)} (traceback in {log})", err=True)
            sys.exit(EXIT_INPUT)
        except Exception as exc:  # noqa: BLE001 - the last line of defence, by design
            log = _write_traceback_log()
            click.echo(
                f"kneetribo: internal error: {type(exc).__name__}: {_one_line(exc)} "
                f"(traceback in {log}; please report it)",
                err=True,
            )
            sys.exit(EXIT_FAILURE)


@click.group(cls=_KneetriboGroup)
@click.version_option(__version__, prog_name="kneetribo")
def cli() -> None:
    """kneetribo — gait → knee contact → mixed-EHL lubrication of a total knee replacement."""


cli.add_command(calibrate)
cli.add_command(data_group)
cli.add_command(ehl)
cli.add_command(grf)
cli.add_command(implant)
cli.add_command(msk)
cli.add_command(run)
cli.add_command(sensitivity)
