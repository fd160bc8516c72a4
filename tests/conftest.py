"""Shared test fixtures: where ``../shared`` (real data, the gait2392 model) is, if anywhere."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_path(*parts: str) -> Path:
    """A path inside the project's ``shared`` folder (``$SYNERGYSIM_SHARED`` or ``../shared``)."""
    root = Path(os.environ.get("SYNERGYSIM_SHARED", REPO.parent / "shared"))
    return root.joinpath(*parts)


def require_shared(*parts: str) -> Path:
    """The shared path, or skip the test saying what is missing."""
    path = shared_path(*parts)
    if not path.exists():
        pytest.skip(f"{path} is not here (the shared data folder beside the repository is absent)")
    return path


@pytest.fixture
def uci_dir() -> Path:
    return require_shared("data", "uci_lower_limb")


@pytest.fixture
def spike2_dir() -> Path:
    return require_shared("data", "spike2")


@pytest.fixture
def gait2392_path() -> Path:
    return require_shared("models", "gait2392_thelen2003muscle.osim")


@pytest.fixture(scope="session")
def gait2392_osim() -> Path:
    """Path of gait2392 in ../shared (skips when absent); session-scoped for the model tests."""
    return require_shared("models", "gait2392_thelen2003muscle.osim")


@pytest.fixture(scope="session")
def knee_model():
    """synergysim's own knee model, built once per test session."""
    from synergysim.model import build_knee_model

    return build_knee_model()


@pytest.fixture(scope="session")
def gait2392_model(gait2392_osim):
    """gait2392 loaded as a user model, once per test session."""
    from synergysim.model import load_model

    return load_model(gait2392_osim)


@pytest.fixture(scope="session")
def surface(knee_model):
    """The fast torque evaluator of the knee model."""
    from synergysim.protocol import TorqueSurface

    return TorqueSurface(knee_model)
