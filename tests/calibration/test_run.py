"""A run with a dynamometer (issue 18, item 2): after calibration, the torques table's
``active_torque_nm`` (each trial's torque on the subject's calibrated leg minus that leg's torque at
rest in the same posture) is like with like with the measured plateau minus rest."""

from __future__ import annotations

import numpy as np

from synergysim.calibration import fit_metrics

#: The run's cheapest settings that keep the calibration: no evolved patterns, no OpenSim files.
FAST = {"evolve": {"solver": "static-opt", "runs": 0}, "model": {"opensim_files": False}, "report": {"dpi": 40},
        "calibration": {"cv": "none"}}


def test_active_torque_matches_the_measured_torque_per_subject_after_calibration(torque_study, tmp_path):
    from synergysim import run_study

    folder, _ = torque_study
    result = run_study(folder, FAST, out=tmp_path / "out", progress="none")
    assert result.exit_code == 0 and result.extras["calibration"]["mode"] == "dynamometer"
    torques = result.tables["torques"]
    assert (torques["model"] == "calibrated to the dynamometer").all()
    for subject, part in torques.groupby("subject"):
        active = fit_metrics(part["measured_torque_nm"], part["active_torque_nm"])
        assert active["n"] == 20 and active["r2"] >= 0.9, (subject, active)
        # the muscle torque, passive force included, is not what a dynamometer's plateau minus rest measures
        whole = fit_metrics(part["measured_torque_nm"], part["muscle_torque_nm"])
        assert abs(whole["bias_nm"]) > abs(active["bias_nm"])
    parameters = result.tables["calibration_parameters"]
    assert {"ci95_low", "ci95_high", "identified", "bound_hit", "confounded_with", "relative_to"} <= set(parameters)
    assert np.all(parameters["ci95_low"] <= parameters["value"]) and np.all(parameters["value"] <= parameters["ci95_high"])
    fit = result.tables["calibration_fit"]
    assert (fit["parameter_set"] == "strength+lengths+gains+shape").all()
