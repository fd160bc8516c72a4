"""The resting-angle search gives exactly what it gave before it walked each pattern's torque
through the fast evaluator's per-pattern interpolation (issue 22 item 2).

``data/fitness_reference.json`` was written by ``data/record_fitness_reference.py`` from the code
of main at 70aa8c3 (the lazy grid walk calling ``muscle_torque`` per chunk and per root-finding
step) on the default OpenSim knee: resting angles of 400 patterns (random ones and the edge
cases: no sign change before the range's end, starts on the range's ends and on grid angles,
patterns at rest and at full activation), the scalar-start evaluator's, and a batched GA run of
four trials x two seeds. They must come back bit for bit (the same brackets, the same root
finder on the same torques). A second check holds the per-pattern path to the generic one (the
torque function's ``muscle_torque``, what any other torque function gets) on fresh random cases.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest


def _recorder():
    path = Path(__file__).parent / "data" / "record_fitness_reference.py"
    spec = importlib.util.spec_from_file_location("record_fitness_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


REFERENCE = json.loads((Path(__file__).parent / "data" / "fitness_reference.json").read_text())


@pytest.fixture(scope="module")
def knee():
    from synergysim.model import build_knee_model
    from synergysim.protocol import knee_torque_function

    return knee_torque_function(build_knee_model())


@pytest.fixture(scope="module")
def now() -> dict:
    return json.loads(json.dumps(_recorder().record()))


class _Generic:
    """The knee without per-pattern torques: the search falls back to ``muscle_torque``."""

    def __init__(self, knee):
        self._knee = knee
        for name in ("angle_range_deg", "channels", "agonists", "reference_channel", "torque_angle_sign"):
            setattr(self, name, getattr(knee, name))

    def muscle_torque(self, angle_deg, activations):
        return self._knee.muscle_torque(angle_deg, activations)

    def gravity_moment(self, angle_deg):
        return self._knee.gravity_moment(angle_deg)


@pytest.mark.parametrize("key", ["resting_angles", "resting_scalar_start", "batched"])
def test_the_search_gives_exactly_the_recorded_result(now, key):
    assert now[key] == REFERENCE[key]


def test_the_recorded_cases_cover_the_edge_cases(knee):
    # the reference would not test the walk's ends if its cases did not reach them
    lo, hi = knee.angle_range_deg
    angles = np.array(REFERENCE["resting_angles"])
    assert (angles == lo).sum() >= 50 and (angles == hi).sum() >= 50  # no sign change before an end
    inside = (angles > lo) & (angles < hi)
    assert inside.sum() >= 100  # roots refined inside a bracket
    assert np.all(angles[80:90] == hi) and np.all(angles[90:100] == lo)  # counter torques no muscle beats


def test_per_pattern_torques_equal_the_generic_path_on_fresh_cases(knee):
    from synergysim.evolve import StaticRestingAngle

    rng = np.random.default_rng(7)
    lo, hi = knee.angle_range_deg
    fast, generic = StaticRestingAngle(knee), StaticRestingAngle(_Generic(knee))
    grid = fast._grid
    for _ in range(3):
        n = 300
        A = rng.random((n, 7)) * (rng.random((n, 7)) < 0.8)
        start = np.where(rng.random(n) < 0.2, grid[rng.integers(0, grid.size, n)], rng.uniform(lo, hi, n))
        counter = rng.uniform(-80.0, 150.0, n)
        got = fast.resting_angles(A, start_angle_deg=start, counter_torque_nm=counter)
        want = generic.resting_angles(A, start_angle_deg=start, counter_torque_nm=counter)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(fast(A, start_angle_deg=float(start[0]), counter_torque_nm=40.0),
                                      generic(A, start_angle_deg=float(start[0]), counter_torque_nm=40.0))


def test_several_sign_changes_ahead_stop_at_the_first_as_the_generic_path(knee):
    # patterns whose net torque changes sign more than once in the direction of motion: the walk
    # (and the angles its bounds pass) must stop at the first zero met, as the generic walk does
    from synergysim.evolve import StaticRestingAngle

    rng = np.random.default_rng(3)
    fast, generic = StaticRestingAngle(knee), StaticRestingAngle(_Generic(knee))
    grid = fast._grid
    A = rng.random((8000, 7)) * (rng.random((8000, 7)) < 0.7)
    counter = rng.uniform(-40.0, 80.0, 8000)
    start = rng.uniform(*knee.angle_range_deg, 8000)
    net = fast.net_torque(grid[None, :], A[:, None, :], counter[:, None])  # (patterns, grid)
    moving = np.sign(fast.net_torque(start, A, counter))
    ahead = np.where(moving[:, None] > 0, grid[None, :] < start[:, None], grid[None, :] > start[:, None])
    changes = np.array([np.count_nonzero(np.diff(np.sign(row[mask]))) for row, mask in zip(net, ahead)])
    several = np.flatnonzero(changes >= 2)
    assert several.size >= 20
    got = fast.resting_angles(A[several], start_angle_deg=start[several], counter_torque_nm=counter[several])
    want = generic.resting_angles(A[several], start_angle_deg=start[several], counter_torque_nm=counter[several])
    np.testing.assert_array_equal(got, want)
