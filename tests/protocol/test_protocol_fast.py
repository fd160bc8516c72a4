"""The fast vectorised evaluator held to OpenSim's static torque."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.errors import InputError
from synergysim.protocol import TorqueSurface, isometric_knee_torque
from synergysim.recording import CANONICAL_MUSCLES


def _patterns(seed=3, n=40):
    rng = np.random.default_rng(seed)
    angles = rng.uniform(-5.0, 115.0, n)
    activations = rng.uniform(0.0, 1.0, (n, 7))
    activations[rng.uniform(size=activations.shape) < 0.3] = 0.0
    activations[:5] = [[1, 1, 1, 0, 0, 0, 0], [0, 0, 0, 1, 1, 1, 0], [0] * 7, [1] * 7, [0.005] * 7]
    return angles, activations


def test_surface_agrees_with_opensim(knee_model, surface):
    angles, activations = _patterns()
    exact = surface.evaluate(angles, activations)
    fast = surface.muscle_torque(angles, activations)
    for i, (angle, pattern) in enumerate(zip(angles, activations)):
        reference = isometric_knee_torque(knee_model, angle, dict(zip(CANONICAL_MUSCLES, pattern)), include_gravity=False)
        tolerance = max(0.5, 0.01 * abs(reference.knee_torque_nm))
        assert fast[i] == pytest.approx(reference.knee_torque_nm, abs=tolerance)
        assert exact["muscle_torque_nm"][i] == pytest.approx(reference.knee_torque_nm, abs=0.02)
        for j, channel in enumerate(CANONICAL_MUSCLES):  # each channel's own muscle
            entry = reference.muscle(channel)
            assert exact["tendon_force_n"][i, j] == pytest.approx(entry.tendon_force_n, abs=0.05, rel=1e-4)
            assert exact["fibre_length_m"][i, j] == pytest.approx(entry.fibre_length_m, abs=1e-5)
            assert exact["moment_arm_m"][i, j] == pytest.approx(entry.moment_arm_m, abs=2e-5)
        # the heads the channels drive with others or alone (vas_int, semimem, bifemsh, lat_gas) and
        # the passive sartorius, gracilis and tensor fasciae latae
        others = sum(e.torque_nm for e in reference.muscles if e.muscle not in CANONICAL_MUSCLES)
        assert exact["other_muscles_nm"][i] == pytest.approx(others + reference.other_muscles_nm, abs=0.02)


def test_surface_gravity_agrees_with_opensim(knee_model, surface):
    from synergysim.protocol import gravity_moment

    for angle in (0.0, 17.3, 60.0, 99.0):
        assert surface.gravity_moment(angle) == pytest.approx(gravity_moment(knee_model, angle), abs=0.01)


def test_surface_broadcasts(surface):
    angles = np.array([0.0, 30.0, 60.0])
    pattern = np.array([1, 0.5, 0.5, 0, 0, 0, 0])
    one_pattern = surface.muscle_torque(angles, pattern)
    assert one_pattern.shape == (3,)
    many = surface.muscle_torque(60.0, np.tile(pattern, (4, 1)))
    assert many.shape == (4,) and np.allclose(many, one_pattern[2])
    grid = surface.muscle_torque(angles[:, None], np.tile(pattern, (3, 5, 1)))
    assert grid.shape == (3, 5) and np.allclose(grid[:, 0], one_pattern)


def test_surface_monotone_in_extensor_activation(surface):
    levels = np.linspace(0, 1, 21)
    patterns = np.zeros((21, 7))
    patterns[:, 1] = levels  # VL
    torques = surface.muscle_torque(45.0, patterns)
    assert np.all(np.diff(torques) > 0)
    ta = np.zeros((2, 7))
    ta[1, 6] = 1.0
    assert np.ptp(surface.muscle_torque(45.0, ta)) < 1e-9  # TA: no knee moment


def test_surface_max_torques(knee_model, surface):
    maxima = surface.max_torques(60.0)
    reference = isometric_knee_torque(knee_model, 60.0, {"RF": 1, "VL": 1, "VM": 1}, include_gravity=False)
    assert float(maxima["extensors_nm"]) == pytest.approx(reference.knee_torque_nm, rel=0.01)
    assert float(maxima["flexors_nm"]) < 0


def test_surface_bad_input(surface):
    with pytest.raises(InputError, match="range"):
        surface.muscle_torque(170.0, np.zeros(7))
    with pytest.raises(InputError, match="\\[0, 1\\]"):
        surface.muscle_torque(30.0, np.full(7, 1.2))
    with pytest.raises(InputError, match="7 muscles"):
        surface.muscle_torque(30.0, np.zeros(5))
    with pytest.raises(InputError):
        TorqueSurface(surface.model, step_deg=0.0)


def test_surface_pickles(surface):
    import pickle

    clone = pickle.loads(pickle.dumps(surface))
    pattern = np.array([0.3, 0.9, 0.2, 0.1, 0, 0, 0])
    assert clone.muscle_torque(50.0, pattern) == pytest.approx(surface.muscle_torque(50.0, pattern))


# ------------------------------------------------------------------ per-pattern torques (issue 22)


def test_pattern_torques_equal_muscle_torque_bit_for_bit(surface):
    # the resting-angle search relies on it: its brackets and roots, and so the GA's results,
    # are what muscle_torque gives to the last bit
    rng = np.random.default_rng(11)
    lo, hi = surface.angle_range_deg
    _, activations = _patterns(seed=5, n=60)
    grid = np.linspace(lo, hi, 132)
    curves = surface.pattern_torques(activations, grid_deg=grid)
    # any angles: the range's ends, the table's own angles, and random ones
    angles = np.concatenate([[lo, hi], surface.angles_deg[rng.integers(0, surface.angles_deg.size, 18)],
                             rng.uniform(lo, hi, 40)])
    rows = np.arange(60)
    np.testing.assert_array_equal(curves.muscle_torque(angles, rows), surface.muscle_torque(angles, activations))
    shuffled = rng.permutation(60)
    np.testing.assert_array_equal(curves.muscle_torque(angles, shuffled),
                                  surface.muscle_torque(angles, activations[shuffled]))
    # the grid's angles, every pattern at several of them (steps x patterns)
    index = rng.integers(0, grid.size, (9, 25))
    chosen = rng.choice(60, 25, replace=False)
    want = surface.muscle_torque(grid[index], activations[chosen][None, :, :])
    np.testing.assert_array_equal(curves.grid_torque(index, chosen), want)


def test_pattern_torques_check_their_input(surface):
    with pytest.raises(InputError, match="\\[0, 1\\]"):
        surface.pattern_torques(np.full((3, 7), 1.5))
    with pytest.raises(InputError, match="7 muscles"):
        surface.pattern_torques(np.zeros((3, 5)))
    with pytest.raises(InputError, match="range"):
        surface.pattern_torques(np.zeros((3, 7)), grid_deg=[0.0, 170.0])
    with pytest.raises(InputError, match="grid_deg"):
        surface.pattern_torques(np.zeros((3, 7))).grid_torque(np.zeros((1, 3), int), np.arange(3))
    # without the activation table every call solves the equilibrium: no per-pattern torques
    assert TorqueSurface(surface.model, activation_step=None).pattern_torques(np.zeros((2, 7))) is None


def test_grid_bounds_hold_the_torque_at_every_angle_of_their_block(surface):
    # the resting-angle search skips the grid angles these bounds prove to keep the motion going
    rng = np.random.default_rng(12)
    lo, hi = surface.angle_range_deg
    grid = np.linspace(lo, hi, 132)
    _, activations = _patterns(seed=8, n=80)
    curves = surface.pattern_torques(activations, grid_deg=grid)
    rows = np.arange(80)
    low, high, slack = curves.grid_bounds(rows)
    torque = curves.grid_torque(np.broadcast_to(np.arange(grid.size)[:, None], (grid.size, 80)), rows)  # (grid, patterns)
    block = np.arange(grid.size) // curves.block
    assert low.shape == (80, block.max() + 1)
    assert np.all(torque >= low[:, block].T - slack[:, block].T) and np.all(torque <= high[:, block].T + slack[:, block].T)
    # and they are bounds worth having: within a few N·m of the torque's range in most blocks
    width = (high - low)[:, block].T
    assert np.median(width) < 0.5 * np.median(np.abs(torque)) and np.all(slack < 1e-5)
    # a shuffled subset gets its own rows' bounds
    chosen = rng.choice(80, 20, replace=False)
    np.testing.assert_array_equal(curves.grid_bounds(chosen)[0], low[chosen])
    # one block per pattern (the search tries each pattern's first block alone): the same bounds
    blocks = rng.integers(0, low.shape[1], 20)
    one_low, one_high, one_slack = curves.block_bounds(chosen, blocks)
    np.testing.assert_allclose(one_low, low[chosen, blocks], rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(one_high, high[chosen, blocks], rtol=1e-14, atol=1e-12)
    np.testing.assert_array_equal(one_slack, slack[chosen, blocks])


def _model_variants():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "model" / "variants.py"
    spec = importlib.util.spec_from_file_location("synergysim_test_model_variants_fast", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("variant", ["millard", "degroote", "lumped_hamstrings_gastroc"])
def test_pattern_torques_and_resting_angles_on_other_muscle_classes(variant, knee_model, tmp_path):
    # OpenSim-tabled muscle classes and a lumped muscle (a mean of channels): the per-pattern path
    # is still muscle_torque's, and the resting-angle search through it the generic one's
    from synergysim.evolve import StaticRestingAngle
    from synergysim.model import load_model
    from synergysim.protocol import knee_torque_function

    osim = _model_variants().build_variant(variant, knee_model.export(tmp_path / "knee.osim"), tmp_path)
    surface = TorqueSurface(load_model(osim))
    rng = np.random.default_rng(21)
    lo, hi = surface.angle_range_deg
    A = rng.random((120, 7)) * (rng.random((120, 7)) < 0.8)
    angles = rng.uniform(lo, hi, 120)
    curves = surface.pattern_torques(A)
    np.testing.assert_array_equal(curves.muscle_torque(angles, np.arange(120)), surface.muscle_torque(angles, A))

    knee = knee_torque_function(surface.model, surface)

    class Generic:  # the same knee without per-pattern torques
        angle_range_deg, channels, torque_angle_sign = knee.angle_range_deg, knee.channels, knee.torque_angle_sign
        muscle_torque, gravity_moment = knee.muscle_torque, knee.gravity_moment

    start, counter = rng.uniform(lo, hi, 120), rng.uniform(-60.0, 120.0, 120)
    np.testing.assert_array_equal(
        StaticRestingAngle(knee).resting_angles(A, start_angle_deg=start, counter_torque_nm=counter),
        StaticRestingAngle(Generic()).resting_angles(A, start_angle_deg=start, counter_torque_nm=counter))
