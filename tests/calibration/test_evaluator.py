"""The scaled leg in numpy held to OpenSim, the calibrated .osim, and the EMG-to-activation shape."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.calibration.evaluator import LegEvaluator
from synergysim.calibration.fit import active_torques
from synergysim.calibration.parameters import (
    BOUNDS, activation_from_emg, muscle_groups, parameter_set, reference_channel,
)
from synergysim.errors import InputError
from synergysim.model import load_model, muscle_parameters, scaled_knee_model
from synergysim.protocol import isometric_knee_torque
from synergysim.recording import CANONICAL_MUSCLES


def test_evaluator_matches_opensim_on_a_scaled_leg(knee, tmp_path):
    rng = np.random.default_rng(4)
    muscles = knee.torque_muscles()
    scales = {m: {"max_isometric_force": rng.uniform(0.6, 2.0), "optimal_fiber_length": rng.uniform(0.85, 1.15),
                  "tendon_slack_length": rng.uniform(0.9, 1.1)} for m in muscles}
    leg = scaled_knee_model(knee, scales, tmp_path / "leg.osim")
    angles = np.array([0.0, 25.0, 60.0, 95.0])
    acts = rng.uniform(0.0, 1.0, (4, 7))
    evaluator = LegEvaluator(knee, angles)
    params = evaluator.parameters(*[np.array([scales[m][k] for m in evaluator.muscles])
                                    for k in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length")])
    fast = evaluator.torque(evaluator.index(angles), acts, params)
    opensim = [isometric_knee_torque(leg, a, dict(zip(CANONICAL_MUSCLES, act)), include_gravity=False).knee_torque_nm
               for a, act in zip(angles, acts)]
    np.testing.assert_allclose(fast, opensim, rtol=1e-6, atol=1e-5)
    # and the generic leg: no scale, the model's own torque
    generic = evaluator.active_torque(evaluator.index(angles), acts, evaluator.parameters())
    np.testing.assert_allclose(generic, active_torques(knee, angles, acts), atol=1e-5)


def test_the_calibrated_osim_holds_the_scaled_parameters_and_loads(knee, tmp_path):
    leg = scaled_knee_model(knee, {"vas_lat_r": {"max_isometric_force": 1.5, "tendon_slack_length": 1.1}},
                            tmp_path / "leg.osim")
    before, after = muscle_parameters(knee)["vas_lat_r"], muscle_parameters(leg)["vas_lat_r"]
    assert after["max_isometric_force"] == pytest.approx(1.5 * before["max_isometric_force"])
    assert after["tendon_slack_length"] == pytest.approx(1.1 * before["tendon_slack_length"])
    assert after["optimal_fiber_length"] == pytest.approx(before["optimal_fiber_length"])
    assert muscle_parameters(leg)["rect_fem_r"] == muscle_parameters(knee)["rect_fem_r"]
    again = load_model(tmp_path / "leg.osim")  # an ordinary OpenSim model file
    assert again.knee_coordinate == knee.knee_coordinate and again.flexion_sign == knee.flexion_sign
    unchanged = scaled_knee_model(knee, {}, tmp_path / "same.osim")
    for angle in (10.0, 70.0):
        acts = {"RF": 0.9, "VL": 0.8, "VM": 0.8, "ST": 0.1}
        assert isometric_knee_torque(unchanged, angle, acts).knee_torque_nm == pytest.approx(
            isometric_knee_torque(knee, angle, acts).knee_torque_nm, abs=1e-8)


@pytest.mark.parametrize("scales, message", [
    ({"nobody_r": {"max_isometric_force": 1.2}}, "no muscle 'nobody_r'"),
    ({"vas_lat_r": {"max_isometric_force": 150}}, "max_isometric_force scale must be a number in 0.1-10"),
    ({"vas_lat_r": {"fmax": 1.2}}, "unknown scale"),
])
def test_bad_scales_are_input_errors(knee, tmp_path, scales, message):
    with pytest.raises(InputError, match=message):
        scaled_knee_model(knee, scales, tmp_path / "leg.osim")
    with pytest.raises(InputError, match="must end in .osim"):
        scaled_knee_model(knee, {}, tmp_path / "leg.txt")


def test_shape_factor_is_lloyd_and_besiers_curve():
    u = np.linspace(0, 1, 11)
    np.testing.assert_allclose(activation_from_emg(u, 1.0, 0.0), u)  # A = 0: linear
    curved = activation_from_emg(u, 1.0, -3.0)
    np.testing.assert_allclose(curved, (np.exp(-3 * u) - 1) / (np.exp(-3) - 1))
    assert curved[0] == 0 and curved[-1] == pytest.approx(1.0) and np.all(curved[1:-1] > u[1:-1])
    assert activation_from_emg(0.8, 1.5, 0.0) == 1.0  # gain x EMG clipped at full activation
    np.testing.assert_allclose(activation_from_emg(u, 1.0, -1e-8), u, atol=1e-8)  # continuous at A -> 0


def test_groups_and_parameters_of_the_built_model(knee):
    groups = muscle_groups(knee)
    # gait2392's whole knee: the heads no electrode reaches are in their synergists' group; TA does
    # not cross the knee, and sartorius, gracilis and tensor fasciae latae are driven by no channel
    assert groups == {"quadriceps": ("rect_fem_r", "vas_lat_r", "vas_med_r", "vas_int_r"),
                      "hamstrings": ("semiten_r", "semimem_r", "bifemlh_r", "bifemsh_r"),
                      "triceps_surae": ("med_gas_r", "lat_gas_r")}
    assert not {"tib_ant_r", "sar_r", "grac_r", "tfl_r"} & {m for members in groups.values() for m in members}
    names = [p.name for p in parameter_set(knee)]
    assert names[:3] == ["strength:quadriceps", "strength:hamstrings", "strength:triceps_surae"]
    # relative gains (the default): each group's reference channel (RF, ST, MG) keeps gain 1
    assert [n for n in names if n.startswith("emg_gain:")] == ["emg_gain:VL", "emg_gain:VM", "emg_gain:BF"]
    assert "emg_gain:TA" not in names and names[-1] == "shape_factor" and len(names) == 13
    absolute = [p.name for p in parameter_set(knee, gains="absolute")]
    assert len(absolute) == 16 and {"emg_gain:RF", "emg_gain:ST", "emg_gain:MG"} <= set(absolute)
    assert reference_channel("quadriceps", ("VL", "VM")) == "VL"  # RF not recorded: the first recorded
    for p in parameter_set(knee, strength="muscles"):
        assert (p.low, p.high) == BOUNDS[p.kind][:2]
    assert len([p for p in parameter_set(knee, strength="muscles", fit_lengths=False, fit_emg=False)]) == 10
