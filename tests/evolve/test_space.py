"""The solution space on the analytic knee: ranges against linear programs, the sample against an
exact rejection sampler, and where the natural pattern lies."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.evolve import (
    LinearKneeTorque,
    activation_ranges,
    activation_ranges_lp,
    locate_pattern,
    reachable_torque_range,
    sample_level_set,
    solution_space,
)


@pytest.mark.parametrize("torque", [-40.0, 0.0, 50.0, 150.0, 200.0])
def test_ranges_equal_the_linear_programs(knee, torque):
    ranges = activation_ranges(knee, angle_deg=60.0, target_torque_nm=torque)
    assert ranges == pytest.approx(activation_ranges_lp(knee.weights(60.0), target_torque_nm=torque), abs=1e-7)


def test_ranges_with_the_max_gene_rule_are_the_hull_over_the_faces():
    # with TA (no knee torque) at 1 every pattern obeys the rule, so only a knee without a free
    # muscle shows the rule's effect: there the faces a_k = 1 are checked by linear programs
    knee = LinearKneeTorque(peak_torque_nm=[50.0, 90.0, 70.0, -25.0, -40.0, -30.0, -5.0])
    w = knee.weights(60.0)
    torque = 60.0
    expected = np.full((7, 2), np.nan)
    for k in range(7):
        # on the face a_k = 1: w'.a' = T - w_k over the other six
        others = [j for j in range(7) if j != k]
        face = activation_ranges_lp(np.r_[w[others], 0.0], target_torque_nm=torque - w[k])[:6]
        for row, j in zip(face, others):
            if np.isfinite(row).all():
                expected[j] = [np.nanmin([expected[j, 0], row[0]]), np.nanmax([expected[j, 1], row[1]])]
        if np.isfinite(face).all():
            expected[k] = [np.nanmin([expected[k, 0], 1.0]), 1.0]
    got = activation_ranges(knee, angle_deg=60.0, target_torque_nm=torque, max_gene=True)
    assert got == pytest.approx(expected, abs=1e-7)
    without = activation_ranges(knee, angle_deg=60.0, target_torque_nm=torque)
    assert np.all(got[:, 0] >= without[:, 0] - 1e-9) and np.all(got[:, 1] <= without[:, 1] + 1e-9)


def test_ranges_shrink_as_the_target_approaches_the_maximum(knee):
    _, top = reachable_torque_range(knee, 60.0)
    widths = []
    for fraction in (0.5, 0.7, 0.9, 0.99):
        ranges = activation_ranges(knee, angle_deg=60.0, target_torque_nm=fraction * top)
        widths.append(np.sum(ranges[:6, 1] - ranges[:6, 0]))  # TA has no knee torque: always 0..1
    assert np.all(np.diff(widths) < 0)
    at_max = activation_ranges(knee, angle_deg=60.0, target_torque_nm=top)
    assert at_max[:6] == pytest.approx(np.array([[1, 1], [1, 1], [1, 1], [0, 0], [0, 0], [0, 0]]), abs=1e-6)


def test_every_sample_reproduces_the_target_within_1_percent(knee):
    for torque in (30.0, 150.0, 200.0):
        samples = sample_level_set(knee, angle_deg=60.0, target_torque_nm=torque, n_samples=300, seed=1)
        assert len(samples) == 300
        torques = knee.muscle_torque(60.0, samples)
        assert np.abs(torques - torque).max() <= 0.01 * torque
        assert samples.min() >= 0.0 and samples.max() <= 1.0


def test_the_sample_is_uniform_on_the_level_set():
    # three muscles with torque, four without: the level set is a polygon (times a cube). A
    # uniform sample of it by rejection: (a_RF, a_VL) uniform, a_VM solved, kept if inside [0, 1]
    knee = LinearKneeTorque(peak_torque_nm=[50.0, 90.0, 70.0, 0, 0, 0, 0])
    w = knee.weights(60.0)[:3]
    torque = 100.0
    rng = np.random.default_rng(0)
    free = rng.uniform(size=(400_000, 2))
    third = (torque - free @ w[:2]) / w[2]
    keep = (third >= 0) & (third <= 1)
    reference = np.column_stack([free[keep], third[keep]])
    samples = sample_level_set(knee, angle_deg=60.0, target_torque_nm=torque, n_samples=3000, seed=2, thin=5)
    assert samples[:, :3].mean(axis=0) == pytest.approx(reference.mean(axis=0), abs=0.03)
    assert samples[:, :3].std(axis=0) == pytest.approx(reference.std(axis=0), abs=0.03)
    assert samples[:, 3:].mean(axis=0) == pytest.approx([0.5] * 4, abs=0.05)  # free muscles: uniform


def test_natural_pattern_lies_within_the_ranges_near_its_own_samples(knee, natural):
    torque = float(knee.muscle_torque(60.0, natural))
    space = solution_space(knee, angle_deg=60.0, target_torque_nm=torque, natural=natural, n_samples=400, seed=0)
    where = space.natural
    assert where["all_within_ranges"]
    assert where["distance_to_minimum_effort"] == pytest.approx(np.linalg.norm(natural - space.minimum_effort.activations))
    assert 0 < where["distance_to_nearest_sample"] < 1.0
    # a pattern outside the level set's ranges is reported as such
    outside = locate_pattern(np.zeros(7), samples=space.samples, ranges=space.ranges)
    assert not outside["all_within_ranges"] and not outside["within_ranges"]["VL"]
    document = space.to_dict()
    assert document["sample_max_torque_error"] <= 0.01
    assert set(document["ranges"]) == {"RF", "VL", "VM", "ST", "BF", "MG", "TA"}


def test_sampling_is_deterministic_for_a_seed(knee):
    first = sample_level_set(knee, angle_deg=60.0, target_torque_nm=120.0, n_samples=50, seed=7)
    again = sample_level_set(knee, angle_deg=60.0, target_torque_nm=120.0, n_samples=50, seed=7)
    other = sample_level_set(knee, angle_deg=60.0, target_torque_nm=120.0, n_samples=50, seed=8)
    assert np.array_equal(first, again) and not np.array_equal(first, other)


def test_max_gene_samples_obey_the_rule_and_stay_in_its_ranges():
    knee = LinearKneeTorque(peak_torque_nm=[50.0, 90.0, 70.0, -25.0, -40.0, -30.0, -5.0])  # no free muscle
    torque = 60.0
    samples = sample_level_set(knee, angle_deg=60.0, target_torque_nm=torque, n_samples=280, seed=3, max_gene=True)
    assert len(samples) == 280
    assert samples.max(axis=1) == pytest.approx(np.ones(280))
    assert np.abs(knee.muscle_torque(60.0, samples) - torque).max() <= 0.01 * torque
    ranges = activation_ranges(knee, angle_deg=60.0, target_torque_nm=torque, max_gene=True)
    assert np.all(samples >= ranges[:, 0] - 1e-6) and np.all(samples <= ranges[:, 1] + 1e-6)
    # every face that meets the level set is visited
    faces = {int(np.argmax(row)) for row in samples}
    assert faces == {k for k in range(7) if ranges[k, 1] >= 1.0 - 1e-9}
