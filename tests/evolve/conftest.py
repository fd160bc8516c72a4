"""Fixtures of the evolve tests: the analytic knee (answers known in closed form)."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.evolve.analytic import LinearKneeTorque

#: A natural pattern of the kind the EMG gives: quadriceps high, hamstrings low.
NATURAL = np.array([0.8, 1.0, 0.7, 0.1, 0.15, 0.1, 0.05])


@pytest.fixture
def knee() -> LinearKneeTorque:
    return LinearKneeTorque()


@pytest.fixture
def natural() -> np.ndarray:
    return NATURAL.copy()
