"""``run`` with a dynamometer: the [calibration] stage, the calibrated models' torques, the report;
and without one: the same results as a run without calibration."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergysim.errors import InputError

FAST = {"evolve": {"solver": "static-opt"}, "report": {"dpi": 40}}


@pytest.fixture(scope="module")
def calibrated_run(tmp_path_factory):
    from synergysim import run_study
    from synergysim.simulation import write_study

    root = tmp_path_factory.mktemp("calibrated")
    study, out = root / "study", root / "out"
    truth = write_study(study, subjects=2, angles=(0, 30, 60, 90), trials=6, seed=11, rest_s=2.0, trial_s=1.5,
                        with_torque=True)
    return run_study(study, FAST, out=out, progress="none"), study, out, truth


def test_each_subject_is_calibrated_and_validated(calibrated_run):
    result, _, out, _ = calibrated_run
    assert result.exit_code == 0 and result.extras["calibration"]["mode"] == "dynamometer"
    fit = result.tables["calibration_fit"]
    assert list(fit["subject"]) == ["p1", "p2"] and (fit["model"] == "calibrated to the dynamometer").all()
    assert (fit["cv"] == "leave-one-angle-out").all()
    assert (fit["cv_r2"] >= 0.9).all() and (fit["cv_rmse_pct"] <= 10).all()
    assert (fit["cv_rmse_nm"] < fit["generic_rmse_nm"]).all()
    for row in fit.itertuples():  # the fit's notes in the table too, not only in extras.json
        assert row.notes.splitlines() == result.extras["calibration"]["subjects"][row.subject]["notes"]
    predictions = result.tables["calibration_predictions"]
    assert set(predictions["fold"]) == {"fit", "cv"} and len(predictions) == 2 * 2 * 24
    for name in ("calibration_fit", "calibration_parameters", "calibration_predictions"):
        assert (out / f"{name}.parquet").is_file() and (out / f"{name}.csv").is_file()
    assert 'alt="measured vs predicted torque"' in (out / "report.html").read_text()  # the figure, in the page


def test_the_calibrated_model_computes_the_subjects_torques(calibrated_run):
    from synergysim.model import load_model, muscle_parameters
    from synergysim.protocol import isometric_knee_torque
    from synergysim.model import build_knee_model

    result, _, out, _ = calibrated_run
    torques, trials = result.tables["torques"], result.tables["trials"]
    assert (torques["model"] == "calibrated to the dynamometer").all()
    merged = torques.merge(trials, on=["recording", "trial"], suffixes=("", "_trial"))
    np.testing.assert_allclose(merged["measured_torque_nm"], merged["measured_torque_nm_trial"])
    parameters = result.tables["calibration_parameters"]
    strength = parameters[(parameters.subject == "p1") & (parameters.name == "strength:quadriceps")]["value"].iloc[0]
    leg = load_model(out / "calibration" / "p1.osim")
    assert muscle_parameters(leg)["vas_lat_r"]["max_isometric_force"] == pytest.approx(
        strength * muscle_parameters(build_knee_model())["vas_lat_r"]["max_isometric_force"])
    # a trial's torque is the calibrated leg's, at the calibrated activations (gains and A on the EMG)
    row = torques[torques["subject"] == "p1"].iloc[5]
    acts = result.tables["activations"]
    group = acts[(acts.recording == row.recording) & (acts.trial == row.trial)]
    from synergysim.study.calibration import calibrated_activations

    calibrated = calibrated_activations(group, result.extras["calibration"]["subjects"]["p1"])
    assert calibrated != {m: a for m, a in zip(group.muscle, group.activation)}
    expected = isometric_knee_torque(leg, row.knee_angle_deg, calibrated).knee_torque_nm
    assert row.muscle_torque_nm == pytest.approx(expected, abs=1e-6)


def test_the_report_says_which_model_and_shows_the_fit(calibrated_run):
    _, _, out, _ = calibrated_run
    page = (out / "report.html").read_text()
    assert 'id="calibration"' in page and "calibrated to the dynamometer" in page
    assert 'alt="measured vs predicted torque"' in page and "leave-one-angle-out" in page
    assert "the rest before it" in page  # the measured torque's choice is stated


def test_a_resumed_run_reuses_the_calibration(calibrated_run):
    from synergysim import run_study

    result, study, out, _ = calibrated_run
    again = run_study(study, FAST, out=out, resume=True, progress="none")
    assert again.provenance["cache"]["calibration"] == {"cached": 1, "computed": 0}
    pd.testing.assert_frame_equal(again.tables["calibration_fit"].drop(columns="seconds"),
                                  result.tables["calibration_fit"].drop(columns="seconds"))
    pd.testing.assert_frame_equal(again.tables["torques"], result.tables["torques"])


def test_a_study_without_torque_runs_as_without_calibration(tmp_path):
    from synergysim import run_study
    from synergysim.simulation import write_study

    study = tmp_path / "plain"
    write_study(study, subjects=1, angles=(0, 60), trials=2, seed=2, rest_s=2.0, trial_s=1.5)
    auto = run_study(study, FAST, out=tmp_path / "auto", progress="none")
    off = run_study(study, {**FAST, "calibration": {"enabled": "off"}}, out=tmp_path / "off", progress="none")
    assert set(auto.tables) == set(off.tables) and "calibration_fit" not in auto.tables
    for name in auto.tables:
        pd.testing.assert_frame_equal(auto.tables[name], off.tables[name])
    assert "measured_torque_nm" not in auto.tables["trials"] and "model" not in auto.tables["torques"]
    assert "Model: <b>generic</b>" in (tmp_path / "auto" / "report.html").read_text()
    with pytest.raises(InputError, match="calibration is on but no recording has a dynamometer torque in N·m"):
        run_study(study, {**FAST, "calibration": {"enabled": "on"}}, progress="none")


def test_a_normative_run_says_so_and_uses_the_normative_leg(tmp_path):
    from synergysim import run_study
    from synergysim.simulation import write_study

    study = tmp_path / "plain"
    write_study(study, subjects=1, angles=(0, 60), trials=2, seed=2, rest_s=2.0, trial_s=1.5)
    options = {**FAST, "calibration": {"normative": True, "body_mass_kg": {"p1": 82.0}}}
    result = run_study(study, options, out=tmp_path / "out", progress="none")
    fit = result.tables["calibration_fit"]
    label = "normative (Šarabon et al. 2021, adult men, 82.0 kg)"
    assert list(fit["model"]) == [label] and list(fit["cv"]) == ["none"]
    assert (result.tables["torques"]["model"] == label).all()
    assert set(result.tables["calibration_predictions"]["fold"]) == {"normative"}
    page = (tmp_path / "out" / "report.html").read_text()
    assert "Model: <b>normative</b>" in page and "not the default" in page


def test_calibration_mode_and_body_mass_follow_the_section():
    from synergysim.study.calibration import body_mass, calibration_mode

    with_torque = pd.DataFrame({"measured_torque_nm": [120.0, np.nan]})
    unscaled = pd.DataFrame({"measured_torque_nm": [np.nan], "measured_torque_unit": ["unscaled"]})
    assert calibration_mode({"enabled": "auto"}, with_torque) == "dynamometer"
    assert calibration_mode({"enabled": "auto"}, unscaled) == "off"
    assert calibration_mode({"enabled": "off", "normative": True}, with_torque) == "off"
    assert calibration_mode({"enabled": "auto", "normative": True}, unscaled) == "normative"
    with pytest.raises(InputError, match="torque channels in unscaled: give \\[reading\\] torque_nm_per_unit"):
        calibration_mode({"enabled": "on"}, unscaled)
    assert body_mass({"body_mass_kg": 70}, "p1") == 70.0
    assert body_mass({"body_mass_kg": {"p2": 90}}, "p2") == 90.0
    assert body_mass({}, "p1", {"path": ""}) == 75.16  # the built model's, gait2392's body mass
    assert body_mass({}, "p1", {"mass_kg": 68.0}) == 68.0
    with pytest.raises(InputError, match="body_mass_kg: give subject p1's body mass"):
        body_mass({}, "p1", {"path": "my_leg.osim"})
    with pytest.raises(InputError, match="body_mass_kg"):
        body_mass({"body_mass_kg": "heavy"}, "p1")
