"""Package-wide promises: a light import, --help on every command, exit code 2 for bad input."""

from __future__ import annotations

import subprocess
import sys

import click
import pytest

from synergysim.cli import cli

HEAVY = ("opensim", "neo", "dask", "distributed", "matplotlib", "sklearn", "pymoo", "ezc3d", "pyedflib")


def test_import_stays_light():
    code = "import sys, synergysim; print(','.join(m for m in %r if m in sys.modules))" % (HEAVY,)
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == ""


def _command_paths(group: click.Group, prefix=()):
    for name, command in group.commands.items():
        path = (*prefix, name)
        yield path
        if isinstance(command, click.Group):
            yield from _command_paths(command, path)


COMMANDS = sorted(_command_paths(cli))


@pytest.mark.parametrize("path", COMMANDS, ids=[" ".join(p) for p in COMMANDS])
def test_every_command_has_help(path):
    result = subprocess.run(
        [sys.executable, "-m", "synergysim", *path, "--help"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert "Usage:" in result.stdout and len(result.stdout.splitlines()) > 3


def test_unknown_command_exits_2_without_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "synergysim", "no-such-command"], capture_output=True, text=True
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
