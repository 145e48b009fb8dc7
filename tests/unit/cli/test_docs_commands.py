"""Every `kneetribo …` command the README and the guides show names a real sub-command and
only options it has (the history in docs/decisions/ is left as written)."""

from __future__ import annotations

import re
from pathlib import Path

import click

from kneetribo.cli.main import cli

ROOT = Path(__file__).resolve().parents[3]
#: a command in a fenced block (with its backslash continuations) or in inline backticks
_FENCE = re.compile(r"```[a-z]*\n(.*?)```", re.S)
_INLINE = re.compile(r"`(kneetribo [^`]+)`")


def _documents() -> list[Path]:
    docs = [p for p in sorted((ROOT / "docs").glob("*.md"))]
    return [ROOT / "README.md", *docs]


def _commands(text: str) -> list[tuple[str, bool]]:
    """``(command line, in a fenced block)`` for each command shown."""
    found = []
    for block in _FENCE.findall(text):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split("#")[0].strip()
            line = re.sub(r"^[A-Z_]+=\S+\s+", "", line)  # an environment assignment first
            if line.startswith("kneetribo "):
                found.append((line, True))
    found += [(line, False) for line in _INLINE.findall(text)]
    return found


def _alternatives(tokens: list[str]) -> list[list[str]]:
    """The command lines a token like ``steady|transient`` (before any option) stands for."""
    for i, token in enumerate(tokens):
        if token.startswith("-"):
            break
        if "|" in token:
            return [tokens[:i] + [alt] + tokens[i + 1:] for alt in token.split("|")]
    return [tokens]


def _resolve(tokens: list[str]):
    """The click command the tokens name, and the tokens after its name."""
    command: click.Command = cli
    rest = list(tokens)
    while isinstance(command, click.Group) and rest and rest[0] in command.commands:
        command = command.commands[rest.pop(0)]
    return command, rest


def _options(command: click.Command) -> set[str]:
    names = {"--help"}
    for param in command.params:
        if isinstance(param, click.Option):
            names.update(param.opts)
            names.update(param.secondary_opts)
    return names


def test_documented_commands_exist_with_their_options():
    problems = []
    seen = 0
    for path in _documents():
        for line, fenced in _commands(path.read_text(encoding="utf-8")):
            tokens = line.split()[1:]
            # "steady|transient": each alternative must take the options shown
            for variant in _alternatives(tokens):
                command, rest = _resolve(variant)
                if command is cli:
                    # inline prose ("`kneetribo implements …`") is no command; in a code
                    # block the first word must be one
                    if fenced and variant and not variant[0].startswith("-"):
                        problems.append(f"{path.name}: `{line}`: no command {variant[0]}")
                    continue
                seen += 1
                known = _options(command)
                for token in rest:
                    name = token.split("=")[0].rstrip(".,;)]")
                    if token.startswith("--") and name not in known:
                        problems.append(f"{path.name}: `{line}`: {command.name} has no {name}")
    assert seen > 30  # the guides show many commands; a broken extraction would find none
    assert problems == []
