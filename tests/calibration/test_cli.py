"""``synergysim calibrate``: one JSON document, the calibrated models, and bad input (exit 2, one line)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "synergysim", *args], capture_output=True, text=True, cwd=cwd)


def _one_line_error(result, *fragments):
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def test_calibrate_json_is_the_documented_document(torque_study, tmp_path):
    folder, truth = torque_study
    out = tmp_path / "out"
    result = _run("calibrate", str(folder), "--out", str(out), "--cv", "leave-one-angle-out", "--json", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)  # exactly one JSON document on stdout
    assert set(document) == {"subjects", "predictions"}
    assert [s["subject"] for s in document["subjects"]] == ["p1", "p2"]
    for subject in document["subjects"]:
        assert {"subject", "parameters", "parameter_set", "parameter_set_reason", "confounded", "fit", "cv"} <= set(subject)
        assert {"r2", "rmse_nm"} <= set(subject["fit"]) and {"r2", "rmse_nm"} <= set(subject["cv"])
        assert subject["cv"]["r2"] >= 0.9 and subject["cv"]["rmse_pct"] <= 10.0
        # issue 18: each parameter as {"value", "ci95": [lo, hi], "identified", "bound_hit"}, today's names
        assert "strength:quadriceps" in subject["parameters"] and "optimal_fiber_length:quadriceps" in subject["parameters"]
        for name, entry in subject["parameters"].items():
            assert {"value", "ci95", "identified", "bound_hit"} <= set(entry), name
            low, high = entry["ci95"]
            assert low <= entry["value"] <= high and isinstance(entry["identified"], bool)
            assert not (entry["identified"] and (entry["bound_hit"] or entry.get("confounded_with")))
        strength = subject["parameters"]["strength:quadriceps"]
        assert 0.5 <= strength["value"] <= 2.5 and strength["relative_to"].startswith("the study's EMG normalisation")
        assert subject["parameter_set"] == "strength+lengths+gains+shape"  # 4 angles x 5 trials: run by default
        assert "20 usable trials at 4 angle(s)" in subject["parameter_set_reason"]
        assert (out / subject["osim"]).is_file()
    files = {r["file"]: r for r in truth["recordings"]}
    predictions = document["predictions"]
    assert len(predictions) == 2 * 20 * 2  # every trial fitted and predicted held out
    assert {p["fold"] for p in predictions} == {"fit", "cv"}
    for p in predictions:
        assert set(p) >= {"recording", "subject", "knee_angle_deg", "trial", "measured_nm", "predicted_nm", "fold"}
        assert p["recording"] in files and (folder / p["recording"]).is_file()  # relative to STUDY
        assert 1 <= p["trial"] <= 5 and p["knee_angle_deg"] == files[p["recording"]]["knee_angle_deg"]
    for name in ("calibration.json", "measured_vs_predicted.png", "calibration_fit.csv", "calibration_parameters.parquet"):
        assert (out / name).is_file()
    assert json.loads((out / "calibration.json").read_text()) == document
    assert not (tmp_path / "opensim.log").exists()  # OpenSim is silenced
    import pandas as pd

    table = pd.read_parquet(out / "calibration_parameters.parquet")  # the table carries the same columns
    assert {"value", "ci95_low", "ci95_high", "identified", "bound_hit", "confounded_with", "relative_to"} <= set(table)
    assert {"parameter_set", "parameter_set_reason", "confounded"} <= set(pd.read_parquet(out / "calibration_fit.parquet"))


def test_the_cli_parameter_sets_are_the_librarys():
    from synergysim.calibration.fit import PARAMETER_CHOICES
    from synergysim.cli.calibration_commands import PARAMETER_CHOICES as CLI_CHOICES
    from synergysim.schema import KEYS

    assert CLI_CHOICES == PARAMETER_CHOICES == KEYS["calibration", "parameters"].choices


@pytest.fixture(scope="module")
def small_torque_study(tmp_path_factory):
    from synergysim.simulation import write_study

    folder = tmp_path_factory.mktemp("small") / "study"
    truth = write_study(folder, subjects=1, angles=(0, 60), trials=3, seed=5, rest_s=2.0, trial_s=1.5, with_torque=True)
    return folder, truth


def _variant(small_torque_study, tmp_path, change):
    """A copy of the small study with each CSV's lines passed through ``change(header, rows)``."""
    folder, truth = small_torque_study
    copy = tmp_path / "variant"
    for entry in truth["recordings"]:
        source, target = folder / entry["file"], copy / entry["file"]
        target.parent.mkdir(parents=True, exist_ok=True)
        lines = source.read_text().splitlines()
        header, rows = change(lines[0], lines[1:])
        target.write_text("\n".join([header, *rows]) + "\n")
    return copy


def _negate_torque(header, rows):
    out = []
    for line in rows:
        fields = line.split(",")
        fields[8] = f"{-float(fields[8]):.2f}"
        out.append(",".join(fields))
    return header, out


def test_flexion_positive_torque_exits_2_naming_the_recording(small_torque_study, tmp_path):
    study = _variant(small_torque_study, tmp_path, _negate_torque)
    result = _run("calibrate", str(study), "--out", str(tmp_path / "out"))
    _one_line_error(result, "Supine/0deg/p1/p1_0deg.csv", "flexion-positive", "--torque-scale")


def test_torque_without_newton_metres_exits_2(small_torque_study, tmp_path):
    study = _variant(small_torque_study, tmp_path, lambda h, r: (h.replace('"Torque"', '"Torque (V)"'), r))
    result = _run("calibrate", str(study), "--out", str(tmp_path / "out"))
    _one_line_error(result, "unscaled", "--torque-scale")


def test_too_few_angles_fit_what_they_can_or_exit_2_naming_the_option(small_torque_study, tmp_path):
    """2 angles x 3 trials: by default the strength alone (the lengths need 3 angles), and the
    result says why; asking for the lengths is exit 2 naming the subject, what is missing and the
    options."""
    result = _run("calibrate", str(small_torque_study[0]), "--out", str(tmp_path / "out"), "--cv", "none", "--json")
    assert result.returncode == 0, result.stderr
    subject = json.loads(result.stdout)["subjects"][0]
    assert subject["parameter_set"] == "strength" and list(subject["parameters"]) == ["strength:quadriceps"]
    assert "the lengths need trials at 3 angles or more" in subject["parameter_set_reason"]
    refused = _run("calibrate", str(small_torque_study[0]), "--out", str(tmp_path / "lengths"), "--cv", "none",
                   "--parameters", "strength+lengths")
    _one_line_error(refused, "p1", "2 knee angle(s) (0, 60 deg)", "at least 3 angles", "[calibration] parameters")


def test_a_study_without_torque_exits_2_unless_normative(small_torque_study, tmp_path):
    plain = _variant(small_torque_study, tmp_path, lambda h, r: (
        h.replace(',"Torque","Angle"', ""), [",".join(line.split(",")[:8]) for line in r]))
    result = _run("calibrate", str(plain), "--out", str(tmp_path / "out"))
    _one_line_error(result, "nothing to calibrate against", "--normative")
    normative = _run("calibrate", str(plain), "--out", str(tmp_path / "normative"), "--normative", "--body-mass", "80",
                     "--json")
    assert normative.returncode == 0, normative.stderr
    document = json.loads(normative.stdout)
    assert document["subjects"][0]["model"].startswith("normative (Šarabon et al. 2021, adult men, 80.0 kg)")
    assert document["predictions"] == []  # fitted to normative values, no trial of the study
    assert document["subjects"][0]["cv"] is None
    assert (tmp_path / "normative" / "p1.osim").is_file()
    bad = _run("calibrate", str(plain), "--out", str(tmp_path / "bad"), "--normative", "--body-mass", "5")
    _one_line_error(bad, "--body-mass", "20-250 kg")
    choice = _run("calibrate", str(plain), "--out", str(tmp_path / "bad"), "--cv", "k-fold")
    _one_line_error(choice, "--cv")


@pytest.mark.parametrize("scale", ["nan", "inf", "-inf", "0"])
def test_a_torque_scale_that_is_no_scale_is_refused_as_the_option(small_torque_study, tmp_path, scale):
    result = _run("calibrate", str(small_torque_study[0]), "--out", str(tmp_path / "out"), "--torque-scale", scale)
    line = _one_line_error(result, "'--torque-scale'", f"'{scale}' is not a scale", "other than 0")
    assert "p1_0deg.csv" not in line  # the option is named, not a file
    assert not (tmp_path / "out").exists()


def test_a_refused_calibrate_leaves_no_empty_out_it_created(small_torque_study, tmp_path):
    """The study is refused after its recordings are read (too few angles): the folders OUT's
    path created are gone; an OUT that was there before stays, with what it holds."""
    study = str(small_torque_study[0])
    nested = tmp_path / "new" / "out"
    refuse = ("--cv", "none", "--parameters", "strength+lengths")
    _one_line_error(_run("calibrate", study, "--out", str(nested), *refuse), "at least 3 angles")
    assert list(tmp_path.iterdir()) == []
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "notes.txt").write_text("mine\n")
    _one_line_error(_run("calibrate", study, "--out", str(existing), *refuse), "at least 3 angles")
    assert [p.name for p in existing.iterdir()] == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(_run("calibrate", study, "--out", str(empty), *refuse), "at least 3 angles")
    assert empty.is_dir()  # the user's own folder, not one the command made


def test_another_joint_is_calibrated_against_a_dynamometer_only(tmp_path):
    """Issue 17: ``calibrate --joint ankle`` is no longer refused for the joint; a study without a
    torque has nothing to calibrate against (and no normative values are offered), and
    ``--normative`` on the ankle is exit 2 naming the option."""
    study = tmp_path / "ankle"
    made = _run("simulate-study", "--out", str(study), "--joint", "ankle", "--channels", "MG,LG,TA", "--subjects", "1",
                "--angles=-30,10", "--trials", "2", "--seed", "5", "--rest", "2.0")
    assert made.returncode == 0, made.stderr
    line = _one_line_error(_run("calibrate", str(study), "--out", str(tmp_path / "out"), "--joint", "ankle"),
                           "nothing to calibrate against", "no normative values")
    assert "--joint" not in line.split(":")[1]  # not refused for the joint
    _one_line_error(_run("calibrate", str(study), "--out", str(tmp_path / "out"), "--joint", "ankle", "--normative"),
                    "--normative", "knee extension's, not the ankle's plantarflexion")
    assert not (tmp_path / "out").exists()
