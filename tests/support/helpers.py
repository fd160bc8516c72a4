"""Helpers shared by tests of several packages (on pytest's ``pythonpath``, see pyproject.toml)."""

from __future__ import annotations

import os
import subprocess

import pytest

#: A study configuration whose stages are fast (static optimisation, no OpenSim files, no leg
#: picture, no calibration, small figures), for tests about inputs and outputs, not results.
FAST_TOML = """
[evolve]
solver = "static-opt"
[model]
opensim_files = false
[calibration]
enabled = "off"
[report]
dpi = 30
leg_picture = false
"""


def mounted_tmpfs(folder, options: str):
    """``folder`` made and a tmpfs mounted on it with ``options`` (e.g. ``"size=4k"``, ``"ro"``),
    or the test skipped saying why (not root, or no mount here). The caller unmounts it."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root (this test runs as an ordinary user)")
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip() or done.returncode})")
    return folder
