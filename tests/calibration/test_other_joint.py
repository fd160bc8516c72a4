"""Calibration on another joint (issue 17: "calibration groups by function"): the ankle's
plantarflexion on the built leg, groups = the task's agonists (MG, LG: the gastrocnemii) and
antagonists (TA), a planted hidden leg recovered, and the normative curve refused there."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergysim.calibration import CalibrationTrials, active_torques, calibrate, cross_validate
from synergysim.model.calibrated import scaled_knee_model
from synergysim.calibration.parameters import group_channels, muscle_groups
from synergysim.errors import InputError

CHANNELS = ("MG", "LG", "TA")
#: The hidden leg: the plantarflexors 30 % stronger, their fibres 5 % longer.
HIDDEN = {"max_isometric_force": 1.3, "optimal_fiber_length": 1.05}


@pytest.fixture(scope="module")
def ankle():
    from synergysim.model import build_knee_model

    return build_knee_model(joint="ankle", channels=CHANNELS)


@pytest.fixture(scope="module")
def ankle_trials(ankle, tmp_path_factory):
    """4 ankle angles x 5 trials; the torque (plantarflexion positive) is OpenSim's on the hidden
    leg at the trials' activations minus at rest, plus 1 N·m of noise; the EMG is the activation."""
    hidden = scaled_knee_model(ankle, {m: HIDDEN for m in ("med_gas_r", "lat_gas_r")},
                              tmp_path_factory.mktemp("ankle") / "hidden.osim")
    assert (hidden.joint, hidden.channels) == ("ankle", CHANNELS)
    rng = np.random.default_rng(3)
    angles = np.repeat([-20.0, -10.0, 0.0, 10.0], 5)
    acts = np.column_stack([rng.uniform(0.3, 1.0, 20), rng.uniform(0.3, 1.0, 20), rng.uniform(0.02, 0.15, 20)])
    torque = active_torques(hidden, angles, acts) + rng.normal(0.0, 1.0, len(angles))
    return CalibrationTrials(subject="s1", recording=["ankle.csv"] * 20, trial=np.arange(1, 21),
                             condition_angle_deg=angles, angle_deg=angles, emg=acts, activations=acts,
                             torque_nm=torque, channels=CHANNELS)


def test_the_ankles_groups_are_its_agonists_and_antagonists(ankle):
    assert group_channels(ankle) == {"agonists": ("MG", "LG"), "antagonists": ("TA",)}
    assert muscle_groups(ankle) == {"agonists": ("med_gas_r", "lat_gas_r"), "antagonists": ("tib_ant_r",)}


def test_a_hidden_ankle_is_recovered_and_predicts_held_out_angles(ankle, ankle_trials, tmp_path):
    calibration = calibrate(ankle, ankle_trials, osim_path=tmp_path / "s1.osim")
    rows = {row["name"]: row for row in calibration.parameters}
    strength = rows["strength:agonists"]
    assert strength["targets"] == "med_gas_r,lat_gas_r"
    assert strength["value"] == pytest.approx(1.3, rel=0.05) and strength["identified"]
    assert strength["ci95_low"] <= 1.3 <= strength["ci95_high"]
    assert "emg_gain:MG" not in rows  # the task's reference channel keeps gain 1
    assert "antagonists kept generic" in calibration.parameter_set_reason  # TA's few N·m
    for name, row in rows.items():
        if row["identified"]:
            hidden = {"strength:agonists": 1.3, "optimal_fiber_length:agonists": 1.05}.get(name, 1.0)
            if row["kind"] == "shape_factor":
                hidden = 0.0
            assert row["ci95_low"] <= hidden <= row["ci95_high"], name
    assert calibration.model.joint == "ankle" and calibration.fit["opensim_checked"]
    assert calibration.fit["evaluator_max_difference_nm"] < 1e-3 and calibration.fit["r2"] > 0.98
    _, metrics = cross_validate(ankle, ankle_trials, "leave-one-angle-out")
    assert metrics["r2"] >= 0.9 and metrics["rmse_nm"] < 0.5 * metrics["generic"]["rmse_nm"]


def test_the_normative_curve_is_the_knee_extensions(ankle):
    from synergysim.calibration import calibrate_normative
    from synergysim.study.calibration import calibration_mode

    with pytest.raises(InputError, match="normative.*knee extension's, not the ankle's plantarflexion"):
        calibrate_normative(ankle, 80.0)
    with_torque = pd.DataFrame({"measured_torque_nm": [40.0]})
    assert calibration_mode({"enabled": "auto"}, with_torque, task=ankle.task) == "dynamometer"
    with pytest.raises(InputError, match="\\[calibration\\] normative"):
        calibration_mode({"enabled": "auto", "normative": True}, with_torque, task=ankle.task)
    with pytest.raises(InputError, match="the trials have 7 EMG columns, the model's task 3 channels"):
        calibrate(ankle, CalibrationTrials(subject="s1", recording=["r"] * 3, trial=np.arange(1, 4),
                                           condition_angle_deg=np.zeros(3), angle_deg=np.zeros(3),
                                           emg=np.ones((3, 7)), activations=np.ones((3, 7)), torque_nm=np.ones(3)))
