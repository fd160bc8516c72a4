"""The paper's counter-torque protocol agrees with the static method; releasing the knee."""

from __future__ import annotations

import pytest

from synergysim.errors import InputError
from synergysim.protocol import counter_torque_protocol, isometric_knee_torque, release_knee

PATTERNS = {
    "quadriceps": {"RF": 1.0, "VL": 0.8, "VM": 0.9, "ST": 0.1, "BF": 0.1},
    "submaximal": {"RF": 0.2, "VL": 0.35, "VM": 0.3, "MG": 0.2, "TA": 0.4},
    "hamstrings": {"ST": 0.9, "BF": 1.0, "RF": 0.05},
}


@pytest.mark.parametrize("angle", (0.0, 30.0, 60.0, 90.0))
@pytest.mark.parametrize("name", sorted(PATTERNS))
def test_bisection_agrees_with_static_within_3_percent(knee_model, angle, name):
    pattern = PATTERNS[name]
    static = isometric_knee_torque(knee_model, angle, pattern)
    result = counter_torque_protocol(knee_model, angle, pattern, search="bisection")
    assert result.muscle_torque_nm == pytest.approx(static.knee_torque_nm, rel=0.03)
    assert result.muscle_torque_nm == pytest.approx(static.knee_torque_nm, abs=0.2)
    assert result.counter_torque_nm == pytest.approx(result.muscle_torque_nm + result.gravity_moment_nm)
    assert result.gravity_moment_nm == pytest.approx(static.gravity_moment_nm)


@pytest.mark.parametrize("angle, name", [(20.0, "quadriceps"), (75.0, "hamstrings")])
def test_ramp_agrees_with_static_within_3_percent(knee_model, angle, name):
    pattern = PATTERNS[name]
    static = isometric_knee_torque(knee_model, angle, pattern)
    result = counter_torque_protocol(knee_model, angle, pattern, search="ramp")
    assert result.muscle_torque_nm == pytest.approx(static.knee_torque_nm, rel=0.03)
    # the coarse ramp steps by 10 N·m (up against extension, down against net flexion) until the
    # knee stops extending, then a fine ramp of 1 N·m restarts from the last step below
    counters = [c for c, _ in result.trials]
    sign = 1.0 if static.knee_torque_nm + static.gravity_moment_nm > 0 else -1.0
    flipped = next(i for i, (_, d) in enumerate(result.trials) if (d >= 0) == (sign > 0))
    coarse = [b - a for a, b in zip(counters[: flipped + 1], counters[1 : flipped + 1])]
    assert coarse and all(step == pytest.approx(10.0 * sign) for step in coarse)
    fine = [b - a for a, b in zip(counters[flipped + 1 :], counters[flipped + 2 :])]
    assert all(step == pytest.approx(1.0 * sign) for step in fine)


def test_counter_torque_holds_and_less_lets_the_knee_extend(knee_model):
    pattern = PATTERNS["quadriceps"]
    result = counter_torque_protocol(knee_model, 60.0, pattern)
    held = release_knee(knee_model, 60.0, pattern, result.counter_torque_nm, duration_s=0.2)
    assert abs(held.final_angle_deg - 60.0) < 0.05
    weaker = release_knee(knee_model, 60.0, pattern, result.counter_torque_nm - 40.0, duration_s=0.2)
    assert weaker.final_angle_deg < 50.0  # extends
    assert weaker.times_s[0] == 0.0 and weaker.times_s[-1] == pytest.approx(0.2)
    assert list(weaker.angles_deg) == sorted(weaker.angles_deg, reverse=True)


def test_bad_protocol_options(knee_model):
    with pytest.raises(InputError):
        counter_torque_protocol(knee_model, 60.0, {"RF": 1.0}, search="golden")
    with pytest.raises(InputError):
        counter_torque_protocol(knee_model, 60.0, {"RF": 1.0}, window_s=0.0)
    with pytest.raises(InputError):
        release_knee(knee_model, 60.0, {"RF": 1.0}, float("inf"))
