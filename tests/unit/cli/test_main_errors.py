"""The top-level handler: one line on stderr, the right exit code, the traceback in a log."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from kneetribo.cli.main import EXIT_BROKEN_PIPE, EXIT_FAILURE, EXIT_INPUT, _KneetriboGroup
from kneetribo.errors import ConvergenceError, InputError


def _group_raising(exc: BaseException) -> click.Group:
    @click.group(cls=_KneetriboGroup)
    def group() -> None:
        pass

    @group.command()
    def boom() -> None:
        raise exc

    return group


@pytest.mark.parametrize(
    ("exc", "code", "start", "logged"),
    [
        (InputError("file x.csv, row 3, column load_N: expected a number"), EXIT_INPUT,
         "kneetribo: error: file x.csv, row 3", False),
        (ValueError("radius_m must be positive\nand finite"), EXIT_INPUT,
         "kneetribo: error: radius_m must be positive and finite", True),
        (ConvergenceError("stalled at t = 0.27 s"), EXIT_FAILURE,
         "kneetribo: did not converge: stalled at t = 0.27 s", False),
        (ZeroDivisionError("float division by zero"), EXIT_FAILURE,
         "kneetribo: internal error: ZeroDivisionError: float division by zero", True),
    ],
)
def test_one_line_exit_code_and_log(tmp_path, monkeypatch, exc, code, start, logged):
    monkeypatch.setenv("KNEETRIBO_LOG_DIR", str(tmp_path / "logs"))
    result = CliRunner().invoke(_group_raising(exc), ["boom"])
    assert result.exit_code == code
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert lines[0].startswith(start)
    assert "Traceback" not in result.output
    match = re.search(r"traceback in (\S+?)[;)]", lines[0])
    assert bool(match) == logged
    if logged:
        log = Path(match.group(1))
        assert log.parent == tmp_path / "logs"
        assert "Traceback (most recent call last)" in log.read_text()
        assert type(exc).__name__ in log.read_text()


def test_usage_errors_stay_clicks(tmp_path, monkeypatch):
    monkeypatch.setenv("KNEETRIBO_LOG_DIR", str(tmp_path))
    result = CliRunner().invoke(_group_raising(RuntimeError("x")), ["nope"])
    assert result.exit_code == 2
    assert "No such command" in result.output
    assert not list(tmp_path.iterdir())


_CHATTY_GROUP = """
import click
from kneetribo.cli.main import _KneetriboGroup

@click.group(cls=_KneetriboGroup)
def group():
    pass

@group.command()
def chatty():
    for i in range(200_000):  # far more than a pipe buffer holds
        click.echo(f"line {i}")

group()
"""


def test_a_reader_closing_the_pipe_ends_the_command_quietly(tmp_path):
    # `kneetribo ... | head -1`: the command's next write fails with BrokenPipeError; it ends
    # with status 141 (128 + SIGPIPE) and says nothing, as a Unix tool does
    import subprocess
    import sys

    script = tmp_path / "chatty.py"
    script.write_text(_CHATTY_GROUP)
    proc = subprocess.Popen(
        [sys.executable, str(script), "chatty"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert proc.stdout.readline() == b"line 0\n"
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == EXIT_BROKEN_PIPE
    assert stderr == ""
