"""The compiled loops of the fast evaluator (synergysim.protocol._kernels) held to the numpy
operations they replace and to scipy's spline, bit for bit: the GA's results depend on every bit
of the resting angles (tests/evolve/test_fitness_reference.py holds those to a recorded run)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from synergysim.evolve import StaticRestingAngle
from synergysim.protocol import TorqueSurface
from synergysim.protocol import _kernels as kernels


@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 13, 14, 15, 16, 17, 31, 64, 127, 128])
def test_the_muscle_sum_is_numpys_to_the_last_bit(n):
    # numpy sums a row in 8 running sums from 8 terms on: a plain loop differs in the last bits
    rng = np.random.default_rng(n)
    rows = rng.standard_normal((2000, n)) * 10.0 ** rng.integers(-3, 4, (2000, n))
    got = np.array([kernels._sum_as_numpy.py_func(row, n) for row in rows[:50]])
    np.testing.assert_array_equal(got, np.add.reduce(rows[:50], axis=-1))
    # through a compiled caller (the kernels inline it)
    surface_like = _one_row_sums(rows)
    np.testing.assert_array_equal(surface_like, np.add.reduce(rows, axis=-1))


def _one_row_sums(rows):
    import numba

    @numba.njit
    def sums(x):
        out = np.empty(x.shape[0])
        for i in range(x.shape[0]):
            out[i] = kernels._sum_as_numpy(x[i], x.shape[1])
        return out

    return sums(rows)


def test_the_spline_is_scipys_cubic_spline_to_the_last_bit(surface):
    rng = np.random.default_rng(4)
    spline = surface.gravity_spline()
    breaks = spline.x
    # inside, on every breakpoint and one ulp either side of it, and both ends
    x = np.concatenate([rng.uniform(breaks[0], breaks[-1], 20000), breaks, np.nextafter(breaks[1:], -np.inf),
                        np.nextafter(breaks[:-1], np.inf)])
    np.testing.assert_array_equal(kernels.spline_at(x, breaks, spline.c), spline(x))
    for size in (4, 9, 60):  # other splines: uneven breakpoints, large values
        knots = np.sort(rng.uniform(-50.0, 150.0, size))
        other = CubicSpline(knots, rng.standard_normal(size) * 300.0)
        x = rng.uniform(knots[0], knots[-1], 5000)
        np.testing.assert_array_equal(kernels.spline_at(x, other.x, other.c), other(x))


def test_compiled_pattern_torques_are_numpys(surface):
    rng = np.random.default_rng(8)
    lo, hi = surface.angle_range_deg
    A = rng.random((90, 7)) * (rng.random((90, 7)) < 0.75)
    grid = np.linspace(lo, hi, 132)
    compiled = surface.pattern_torques(A, grid_deg=grid)
    numpy = surface.pattern_torques(A, grid_deg=grid, compiled=False)
    assert compiled.compiled and not numpy.compiled
    angles = np.concatenate([[lo, hi], surface.angles_deg[rng.integers(0, surface.angles_deg.size, 30)],
                             rng.uniform(lo, hi, 200)])
    rows = rng.integers(0, 90, angles.size)
    np.testing.assert_array_equal(compiled.muscle_torque(angles, rows), numpy.muscle_torque(angles, rows))
    index = rng.integers(0, grid.size, (11, 40))
    chosen = rng.choice(90, 40, replace=False)
    np.testing.assert_array_equal(compiled.grid_torque(index, chosen), numpy.grid_torque(index, chosen))
    assert numpy.walk(grid, np.zeros(grid.size), np.arange(3), np.zeros(90, int), np.ones(90, int), np.ones(90),
                      np.zeros(90), np.zeros(90), np.ones(90), negate=False) is None


def _populations(torque_function, rng, n=1500):
    """Patterns as a GA meets them: random ones, sparse ones, and near-balanced ones (the counter
    torque the pattern's own net torque at an angle near its start, so the zero is close)."""
    lo, hi = torque_function.angle_range_deg
    n_channels = len(torque_function.channels)
    A = rng.random((n, n_channels)) ** rng.uniform(0.5, 4.0, (n, 1))
    A[: n // 3] *= rng.random((n // 3, n_channels)) < 0.4
    start = rng.uniform(lo, hi, n)
    counter = rng.uniform(-80.0, 80.0, n)
    near = np.arange(n // 3, 2 * n // 3)
    where = np.clip(start[near] + rng.normal(0.0, 4.0, near.size), lo, hi)
    counter[near] = (torque_function.muscle_torque(where, A[near]) + torque_function.gravity_moment(where))
    start[: 20] = lo  # released at the range's ends
    start[20:40] = hi
    return A, start, counter


def _same_resting_angles(torque_function, seed):
    rng = np.random.default_rng(seed)
    A, start, counter = _populations(torque_function, rng)
    compiled = StaticRestingAngle(torque_function)
    numpy = StaticRestingAngle(torque_function, compiled=False)
    got = compiled.resting_angles_and_torque(A, start_angle_deg=start, counter_torque_nm=counter)
    want = numpy.resting_angles_and_torque(A, start_angle_deg=start, counter_torque_nm=counter)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    return got[0]


def test_compiled_resting_angles_are_numpys_on_the_knee(surface):
    from synergysim.protocol import knee_torque_function

    for torque_function in (surface, knee_torque_function(surface.model, surface)):
        resting = _same_resting_angles(torque_function, seed=31)
        lo, hi = surface.angle_range_deg
        inside = (resting > lo + 1e-6) & (resting < hi - 1e-6)
        assert 0.2 < inside.mean() < 0.99  # zeros inside the range and runs to its ends, both exercised


def _elbow_builder():
    path = Path(__file__).resolve().parents[1] / "model" / "test_joints.py"
    spec = importlib.util.spec_from_file_location("synergysim_test_joints_for_kernels", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module._build_elbow


def test_compiled_resting_angles_are_numpys_where_a_positive_torque_raises_the_angle(tmp_path):
    # the elbow's flexion task: a positive torque raises the angle, the search negates the net torque
    from synergysim.model import load_model
    from synergysim.protocol import knee_torque_function

    elbow = load_model(_elbow_builder()(tmp_path / "elbow.osim"), joint="elbow")
    surface = TorqueSurface(elbow)
    torque_function = knee_torque_function(elbow, surface)
    assert StaticRestingAngle(torque_function)._negate
    _same_resting_angles(torque_function, seed=5)


def test_numpy_is_used_where_the_compiled_loops_do_not_apply(surface, monkeypatch):
    # more muscles than the compiled sum follows numpy's order for: numpy's operations, the same answers
    monkeypatch.setattr(kernels, "MAX_MUSCLES", 3)
    rng = np.random.default_rng(2)
    A = rng.random((30, 7))
    curves = surface.pattern_torques(A, grid_deg=np.linspace(*surface.angle_range_deg, 20))
    assert not curves.compiled
    assert curves.walk(np.zeros(20), np.zeros(20), np.arange(3), np.zeros(30, int), np.ones(30, int), np.ones(30),
                       np.zeros(30), np.zeros(30), np.ones(30), negate=False) is None
    _same_resting_angles(surface, seed=9)


def test_each_loop_is_compiled_once_whatever_arrays_it_is_given(surface):
    # numba compiles a loop again for read-only or non-contiguous arrays (about a second each):
    # a surface whose tables are read-only (as Dask hands them over) and broadcast inputs use
    # the loops compiled at import
    import pickle

    copy = pickle.loads(pickle.dumps(surface))
    for name in ("_force_table", "_arms"):
        getattr(copy, name).setflags(write=False)
    rng = np.random.default_rng(12)
    A, start, counter = _populations(copy, rng, n=300)
    StaticRestingAngle(copy).resting_angles_and_torque(A, start_angle_deg=np.broadcast_to(start[:1], (300,)),
                                                       counter_torque_nm=counter)
    curves = copy.pattern_torques(A[:, ::-1][:, ::-1], grid_deg=np.linspace(*copy.angle_range_deg, 30))
    curves.muscle_torque(np.broadcast_to(20.0, (5,)), np.broadcast_to(np.int64(1), (5,)))
    curves.grid_torque(np.broadcast_to(np.arange(3)[:, None], (3, 4)), np.arange(4))
    for loop in (kernels.torque_at_angles, kernels.grid_torque, kernels.walk_grid, kernels.refine):
        assert len(loop.signatures) == 1, loop


def test_without_a_cache_folder_the_loops_are_compiled_in_the_process_with_a_warning(surface, monkeypatch):
    # numba raises at the decoration when it finds no folder to cache in (a read-only install and
    # home): the loops are then compiled without its cache, and a warning says so and what to set
    from numba.core import caching, config

    monkeypatch.setattr(config, "CACHE_LOCATOR_CLASSES", "")
    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])
    path = Path(kernels.__file__)
    spec = importlib.util.spec_from_file_location("synergysim_kernels_without_cache", path)
    module = importlib.util.module_from_spec(spec)
    with pytest.warns(RuntimeWarning, match="NUMBA_CACHE_DIR") as caught:
        spec.loader.exec_module(module)
    assert len([w for w in caught if "cannot cache" in str(w.message)]) == 1
    assert module._cached is False
    rng = np.random.default_rng(3)
    x = rng.uniform(-5.0, 5.0, 300)
    spline = CubicSpline(np.linspace(-5.0, 5.0, 11), rng.standard_normal(11))
    np.testing.assert_array_equal(module.spline_at(x, spline.x, spline.c), spline(x))
