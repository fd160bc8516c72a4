"""Fixtures for the model and protocol tests: models built once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[2]


def gait2392_file() -> Path:
    root = Path(os.environ.get("SYNERGYSIM_SHARED", _REPO.parent / "shared"))
    path = root / "models" / "gait2392_thelen2003muscle.osim"
    if not path.exists():
        pytest.skip(f"{path} is not here (the shared data folder beside the repository is absent)")
    return path


@pytest.fixture(scope="session")
def gait2392_osim():
    """Path of gait2392 in ../shared (skips when absent)."""
    return gait2392_file()


@pytest.fixture(scope="session")
def knee_model():
    from synergysim.model import build_knee_model

    return build_knee_model()


@pytest.fixture(scope="session")
def gait2392_model():
    from synergysim.model import load_model

    return load_model(gait2392_file())


@pytest.fixture(scope="session")
def surface(knee_model):
    from synergysim.protocol import TorqueSurface

    return TorqueSurface(knee_model)
