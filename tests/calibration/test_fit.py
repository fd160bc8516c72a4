"""Per-subject calibration on synthetic studies with a hidden leg (planted answers): the parameter
set the trials support, the 95 % intervals and what they identify, bad input, bounds,
cross-validation and the normative curve."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.calibration import (
    CalibrationTrials, active_torques, calibrate, calibrate_normative, calibration_trials, cross_validate,
    normative_targets,
)
from synergysim.calibration.normative import NORMATIVE_EXTENSION_NM_PER_KG
from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES


def true_trials(truth, trials_table, subject) -> CalibrationTrials:
    """The subject's trials with its TRUE activations as the EMG (on the true scale: every hidden
    EMG gain 1) and the torque and angle measured from the synthetic dynamometer."""
    measured = trials_table.set_index(["recording", "trial"])
    rows = [(entry["file"], t, float(entry["knee_angle_deg"])) for entry in truth["recordings"]
            if entry["subject"] == subject for t in entry["trials"]]
    acts = np.array([[t["activations"][m] for m in CANONICAL_MUSCLES] for _, t, _ in rows])
    torque = np.array([measured.loc[(f, t["index"]), "measured_torque_nm"] for f, t, _ in rows])
    angle = np.array([measured.loc[(f, t["index"]), "measured_angle_deg"] for f, t, _ in rows])
    return CalibrationTrials(subject=subject, recording=[f for f, _, _ in rows], trial=np.array([t["index"] for _, t, _ in rows]),
                             condition_angle_deg=np.array([c for _, _, c in rows]), angle_deg=angle, emg=acts,
                             activations=acts, torque_nm=torque)


def hidden_value(truth, subject, name) -> float:
    """The hidden value of a fitted parameter on the true activation scale (gains 1, A = 0, and the
    generic 1 for a group or kind the hidden leg does not change)."""
    kind, _, target = name.partition(":")
    if kind == "emg_gain":
        return 1.0
    if kind == "shape_factor":
        return 0.0
    return float(truth["legs"][subject]["parameters"].get(kind, {}).get(target, 1.0))


def _rows(calibration):
    return {row["name"]: row for row in calibration.parameters}


@pytest.mark.parametrize("subject", ["p1", "p2"])
def test_hidden_leg_is_recovered_from_true_activations(knee, torque_study, study_tables, subject):
    """With the activations on their true scale, strength and lengths of the quadriceps: the hidden
    strength within 10 %, every identified parameter's 95 % interval holds its hidden value."""
    truth = torque_study[1]
    calibration = calibrate(knee, true_trials(truth, study_tables["trials"], subject), parameters="strength+lengths",
                            groups=("quadriceps",))
    rows = _rows(calibration)
    assert set(rows) == {"strength:quadriceps", "optimal_fiber_length:quadriceps", "tendon_slack_length:quadriceps"}
    assert rows["strength:quadriceps"]["value"] == pytest.approx(hidden_value(truth, subject, "strength:quadriceps"),
                                                                 rel=0.10)
    assert rows["strength:quadriceps"]["relative_to"].startswith("the study's EMG normalisation")
    for name, row in rows.items():
        assert row["ci95_low"] < row["value"] < row["ci95_high"]
        if row["identified"]:
            assert row["ci95_low"] <= hidden_value(truth, subject, name) <= row["ci95_high"], name
    assert calibration.fit["opensim_checked"] and calibration.fit["r2"] > 0.98
    assert calibration.fit["evaluator_max_difference_nm"] < 1e-3  # the fast evaluator is OpenSim's torque


@pytest.mark.parametrize("subject", ["p1", "p2"])
def test_default_calibration_runs_on_4_angles_by_5_trials_and_predicts_held_out_angles(knee, study_tables, subject,
                                                                                          tmp_path):
    """Issue 18: the ordinary design (4 angles x 5 trials, refused before with "15 usable trials
    for 16 parameters") runs by default; leave-one-angle-out R² >= 0.9 and RMSE <= 10 % of the
    subject's peak torque, clearly better than the uncalibrated model; the result says which
    parameters it fitted and why (the hamstrings and triceps surae, whose co-activation gives a few
    N·m in knee extension, kept generic); the .osim loads."""
    from synergysim.model import load_model

    data = calibration_trials(study_tables["activations"], study_tables["trials"], subject=subject)
    assert len(data) == 20 and data.distinct_angles() == [0.0, 30.0, 60.0, 90.0]
    calibration = calibrate(knee, data, osim_path=tmp_path / f"{subject}.osim")
    assert calibration.parameter_set == "strength+lengths+gains+shape"
    assert "20 usable trials at 4 angle(s), at least 3 per parameter" in calibration.parameter_set_reason
    assert "[calibration] parameters" in calibration.parameter_set_reason
    assert "hamstrings kept generic (its torque in these trials is at most" in calibration.parameter_set_reason
    assert "triceps_surae kept generic" in calibration.parameter_set_reason
    assert calibration.fit["r2"] > 0.95
    assert load_model(tmp_path / f"{subject}.osim").model_muscles == knee.model_muscles
    table, metrics = cross_validate(knee, data, "leave-one-angle-out")
    assert metrics["folds"] == 4 and set(table["held_out"]) == {"0 deg", "30 deg", "60 deg", "90 deg"}
    assert metrics["r2"] >= 0.9 and metrics["rmse_pct"] <= 10.0
    assert metrics["rmse_nm"] < 0.75 * metrics["generic"]["rmse_nm"]


def test_three_angles_by_three_trials_fit_what_they_can_support(knee, study_tables):
    """The smallest design the issue names (3 angles x 3 trials): 9 trials carry 3 parameters
    (strength and the two lengths of the quadriceps), and the reason says why not more."""
    data = calibration_trials(study_tables["activations"], study_tables["trials"], subject="p1")
    small = data.subset((data.condition_angle_deg != 30.0) & (data.trial <= 3))
    assert len(small) == 9
    calibration = calibrate(knee, small, opensim_check=False)
    assert calibration.parameter_set == "strength+lengths"
    assert "strength+lengths+gains (5 parameters) needs 15 trials" in calibration.parameter_set_reason
    assert calibration.fit["r2"] > 0.9
    one_angle = data.subset(data.condition_angle_deg == 60.0)
    fitted = calibrate(knee, one_angle, opensim_check=False)  # one angle: no lengths, and says so
    assert "lengths" not in fitted.parameter_set
    assert "the lengths need trials at 3 angles or more" in fitted.parameter_set_reason


def test_a_confounded_set_is_reported_and_never_identified(knee, torque_study, study_tables):
    """Absolute gains: the quadriceps' strength and the EMG gains of RF, VL and VM multiply each
    other in the torque (exactly, in the linear range): the fit reports the set, identifies none of
    them, and gives the combination the torques fix instead, whose interval holds the hidden
    strength (every true gain is 1, so any product of powers of the gains times the strength is
    the strength)."""
    truth = torque_study[1]
    data = true_trials(truth, study_tables["trials"], "p1")
    calibration = calibrate(knee, data, parameters="strength+lengths+gains+shape", gains="absolute",
                            opensim_check=False)
    rows = _rows(calibration)
    gains = {"emg_gain:RF", "emg_gain:VL", "emg_gain:VM"}
    assert set(rows["strength:quadriceps"]["confounded_with"].split(",")) == gains
    for name in ("strength:quadriceps", *gains):
        assert not rows[name]["identified"], name
    entry = next(p for p in calibration.confounded if p["parameters"][0] == "strength:quadriceps")
    assert entry["r"] > 0.9 and set(entry["parameters"][1:]) == gains
    low, high = entry["combination"]["ci95"]
    assert low <= hidden_value(truth, "p1", "strength:quadriceps") <= high
    assert high / low < 1.25  # the combination is well determined although no factor is
    strength = rows["strength:quadriceps"]
    assert strength["ci95_high"] / strength["ci95_low"] > 1.5  # the strength alone is not
    assert any(note.startswith("strength:quadriceps and emg_gain:RF, emg_gain:VL, emg_gain:VM trade off")
               for note in calibration.notes)
    for row in calibration.parameters:
        assert not (row["identified"] and row["confounded_with"])
    # the same trials with relative gains (the default): no strength-and-reference-gain confound by construction
    relative = _rows(calibrate(knee, data, parameters="strength+lengths+gains+shape", opensim_check=False))
    assert "emg_gain:RF" not in relative


def test_coverage_of_the_95_percent_intervals_over_seeds(knee, torque_study, study_tables, tables_for, tmp_path):
    """Over 3 seeds x 2 subjects (the hidden legs' strength and fibre lengths differ), the default
    calibration on the true activation scale: the 95 % intervals of the identified parameters hold
    the hidden values. Asserted: at least 80 % of at least 10 cases (if the intervals' true
    coverage were 95 %, 80 % or fewer of 10-20 cases would happen less than 1 % of the time; the
    deterministic seeds make the test exact, the band keeps it robust to small changes of the
    optimiser). A confounded parameter is never identified."""
    from synergysim.simulation import write_study

    studies = [(torque_study[1], study_tables)]
    for seed in (23, 37):
        folder = tmp_path / f"seed{seed}"
        truth = write_study(folder, subjects=2, angles=(0, 30, 60, 90), trials=5, seed=seed, rest_s=2.0, trial_s=1.5,
                            with_torque=True)
        studies.append((truth, tables_for(folder)))
    cases = []
    for truth, tables in studies:
        for subject in ("p1", "p2"):
            calibration = calibrate(knee, true_trials(truth, tables["trials"], subject), opensim_check=False)
            for row in calibration.parameters:
                assert not (row["identified"] and (row["confounded_with"] or row["bound_hit"]))
                if row["identified"]:
                    hidden = hidden_value(truth, subject, row["name"])
                    cases.append((subject, row["name"], row["ci95_low"] <= hidden <= row["ci95_high"]))
    assert len(cases) >= 10
    assert sum(inside for *_, inside in cases) >= 0.8 * len(cases), cases


def test_a_planted_strength_beyond_the_bound_ends_on_it_and_says_so(knee, torque_study, study_tables):
    data = true_trials(torque_study[1], study_tables["trials"], "p1")
    strong = data.subset(np.ones(len(data), dtype=bool))
    strong.torque_nm = data.torque_nm * 3.0  # three times the torques: a strength of about 3 x 1.4, past 2.5
    calibration = calibrate(knee, strong, parameters="strength+lengths", opensim_check=False)
    row = _rows(calibration)["strength:quadriceps"]
    assert row["value"] == pytest.approx(2.5) and row["at_bound"] == "high" and row["bound_hit"]
    assert not row["identified"]  # on a bound: the bound, not the data, set it
    assert any("strength:quadriceps ended on its high bound 2.5" in n for n in calibration.notes)
    assert "strength:quadriceps at its high bound" in calibration.bounds_hit[0]


def test_too_few_trials_or_angles_is_an_error_naming_what_is_missing(knee, torque_study, study_tables):
    data = true_trials(torque_study[1], study_tables["trials"], "p1")
    with pytest.raises(InputError, match="p1: 2 usable trial\\(s\\).*needs at least 3"):
        calibrate(knee, data.subset(np.arange(len(data)) < 2))
    one_angle = data.subset(data.condition_angle_deg == 60.0)
    with pytest.raises(InputError, match="p1: trials at 1 knee angle\\(s\\) \\(60 deg\\).*at least 3 angles.*"
                                         "\\[calibration\\] parameters = \"auto\""):
        calibrate(knee, one_angle, parameters="strength+lengths")
    with pytest.raises(InputError, match="3 usable trials for 4 parameters \\(\\[calibration\\] parameters = "
                                         "'strength\\+gains\\+shape'\\).*\"auto\""):
        calibrate(knee, one_angle.subset(np.arange(len(one_angle)) < 3), parameters="strength+gains+shape")
    with pytest.raises(InputError, match="fit_emg = false"):
        calibrate(knee, one_angle, parameters="strength+gains", fit_emg=False)
    fitted = calibrate(knee, one_angle, fit_lengths=False, fit_emg=False, opensim_check=False)  # strength only
    assert [r["name"] for r in fitted.parameters] == ["strength:quadriceps"]
    with pytest.raises(InputError, match="leave-one-angle-out needs trials at 2 knee angles"):
        cross_validate(knee, one_angle, "leave-one-angle-out", fit_lengths=False, fit_emg=False)


def test_flagged_torque_is_left_out_or_refused_never_used_silently(study_tables):
    trials = study_tables["trials"].copy()
    first = trials.index[trials["subject"] == "p1"][0]
    trials.loc[first, "torque_flags"] = "saturated"
    data = calibration_trials(study_tables["activations"], trials, subject="p1")
    assert len(data) == 19 and any("torque saturated; trial left out" in n for n in data.notes)
    recording = trials.loc[first, "recording"]
    trials.loc[trials["recording"] == recording, "torque_flags"] = "flexion-positive"
    with pytest.raises(InputError, match=f"{recording}: cannot calibrate subject p1.*flexion-positive"):
        calibration_trials(study_tables["activations"], trials, subject="p1")
    no_torque = study_tables["trials"].drop(columns=["measured_torque_nm", "measured_torque_value"])
    with pytest.raises(InputError, match="no measured torque"):
        calibration_trials(study_tables["activations"], no_torque, subject="p1")


def test_normative_calibration_lands_in_sarabons_intervals(knee, tmp_path):
    """Šarabon et al. (2021), healthy adult men: knee-extension torque 1.34-2.23 N·m/kg extended,
    2.92-3.45 mid-range, 2.50-3.06 flexed (95 % CIs). The calibrated maximal curve lies inside all
    three at 15, 60 and 90 deg and peaks in mid-range (gait2392's whole knee peaks near 30 deg); a
    parameter on its bound is named in the notes with the reason."""
    targets = normative_targets(80.0)
    assert targets == pytest.approx({15.0: 1.785 * 80, 60.0: 3.185 * 80, 90.0: 2.78 * 80})
    assert normative_targets(60.0, sex="female")[60.0] == pytest.approx(2.41 * 60)
    with pytest.raises(InputError, match="body_mass_kg"):
        normative_targets(5.0)
    calibration = calibrate_normative(knee, 80.0, osim_path=tmp_path / "normative.osim")
    angles = np.arange(0.0, 101.0, 5.0)
    full = np.tile([1.0, 1.0, 1.0, 0, 0, 0, 0], (len(angles), 1))
    generic = active_torques(knee, angles, full)
    calibrated = active_torques(calibration.model, angles, full)
    assert angles[np.argmax(generic)] <= 35.0  # gait2392's peak near 30 deg
    assert 45.0 <= angles[np.argmax(calibrated)] <= 75.0  # in mid-range
    for condition, angle in (("extended", 15.0), ("mid-range", 60.0), ("flexed", 90.0)):
        low, high = NORMATIVE_EXTENSION_NM_PER_KG["male"][condition]
        assert low * 80 <= calibrated[angles == angle][0] <= high * 80, condition
    assert "Šarabon et al. 2021" in calibration.notes[0]
    assert "normative calibration's own set" in calibration.parameter_set_reason  # nobody asked for it
    assert "asked for" not in calibration.parameter_set_reason
    assert [r["name"] for r in calibration.parameters] == [
        "strength:quadriceps", "optimal_fiber_length:quadriceps", "tendon_slack_length:quadriceps"]
    for row in calibration.parameters:
        if row["bound_hit"]:
            assert any(note.startswith(f"{row['name']} is on its {row['at_bound']} bound") and "asks" in note
                       for note in calibration.notes)
    assert calibration.notes[-1] == "The calibrated curve lies within the normative 95 % interval of extended, mid-range, flexed"
