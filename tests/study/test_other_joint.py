"""A study on another joint, end to end: a synthetic ankle (plantarflexion) study written by
``simulate-study --joint ankle``, run on the built leg's ankle; its trial torques equal the
``torque`` command's on the same activations (the known answer: OpenSim's static torque of the
model on the same pattern), and every output says the joint and which direction is positive."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest


def run_cli(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "synergysim", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def ankle_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("ankle")
    study, out = root / "study", root / "out"
    made = run_cli("simulate-study", "--out", study, "--joint", "ankle", "--channels", "MG,LG,TA", "--subjects", 1,
                   "--angles", "-30,10", "--trials", 2, "--seed", 5, "--rest", 2.0)
    assert made.returncode == 0, made.stderr
    config = root / "ankle.toml"
    config.write_text('[model]\njoint = "ankle"\nchannels = ["MG", "LG", "TA"]\n'
                      '[evolve]\ngenerations = 3\npopulation = 10\n[trials]\nn_trials = 2\n')
    result = run_cli("run", study, "--out", out, "--config", config, "--quiet")
    return study, out, result


def test_the_ankle_study_runs_end_to_end(ankle_run):
    study, out, result = ankle_run
    assert result.returncode == 0, result.stderr
    truth = json.loads((study / "ground_truth.json").read_text())
    assert truth["options"]["joint"] == "ankle" and truth["muscles"] == ["MG", "LG", "TA"]
    provenance = json.loads((out / "provenance.json").read_text())
    assert (provenance["model"]["joint"], provenance["model"]["positive"]) == ("ankle", "plantarflexion")
    assert provenance["model"]["channels"] == ["MG", "LG", "TA"]
    evolved = pd.read_parquet(out / "evolved.parquet")
    assert set(evolved["muscle"]) == {"MG", "LG", "TA"}
    comparison = pd.read_parquet(out / "comparison.parquet")
    assert "agonist_share_natural" in comparison and "quadriceps_share_natural" not in comparison
    for path in out.glob("*.parquet"):  # every table names the angle by the joint (dorsiflexion positive)
        columns = set(pd.read_parquet(path).columns)
        assert "knee_angle_deg" not in columns, path.name
    assert {"ankle_angle_deg"} <= set(pd.read_parquet(out / "torques.parquet").columns)
    assert sorted(set(pd.read_parquet(out / "recordings.parquet")["ankle_angle_deg"])) == [-30.0, 10.0]
    report = (out / "report.html").read_text()
    assert "Ankle torque per trial" in report and "plantarflexion torque positive" in report
    assert 'data-chart="leg" data-key="segment picture"' in report  # of the strongest trial, drawn by the page


def test_trial_torques_equal_the_torque_command(ankle_run):
    _, out, result = ankle_run
    assert result.returncode == 0, result.stderr
    torques = pd.read_parquet(out / "torques.parquet")
    activations = pd.read_parquet(out / "activations.parquet")
    assert len(torques) == 4 and (torques["muscle_torque_nm"] > 10).all()  # the plantarflexors are active
    for row in torques.itertuples():
        part = activations[(activations["recording"] == row.recording) & (activations["trial"] == row.trial)]
        pattern = ",".join(f"{m}={v!r}" for m, v in zip(part["muscle"], part["activation"]))
        single = run_cli("torque", "--joint", "ankle", "--channels", "MG,LG,TA", "--angle", row.ankle_angle_deg,
                         "--activations", pattern, "--json")
        assert single.returncode == 0, single.stderr
        document = json.loads(single.stdout)
        assert document["positive"] == "plantarflexion"
        assert document["torque_nm"] == pytest.approx(row.muscle_torque_nm, rel=1e-9)


def test_a_declared_channel_the_model_cannot_place_is_refused(tmp_path, ankle_run):
    study, _, _ = ankle_run
    config = tmp_path / "sol.toml"
    config.write_text('[model]\njoint = "ankle"\nchannels = ["MG", "LG", "SOL", "TA"]\n')
    result = run_cli("run", study, "--out", tmp_path / "out", "--config", config, "--quiet")
    assert result.returncode == 2
    assert "[model] channels" in result.stderr and "SOL" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_a_recorded_channel_outside_the_task_is_a_recorded_warning(tmp_path, ankle_run):
    """LG is recorded but the run declares MG and TA only: LG's activations stay in the tables, no
    model muscle is driven by it, and the recordings table and the report say so."""
    study, _, _ = ankle_run
    config = tmp_path / "two.toml"
    config.write_text('[model]\njoint = "ankle"\nchannels = ["MG", "TA"]\n'
                      '[evolve]\ngenerations = 2\npopulation = 6\n[trials]\nn_trials = 2\n')
    out = tmp_path / "out"
    result = run_cli("run", study, "--out", out, "--config", config, "--quiet")
    assert result.returncode == 0, result.stderr
    recordings = pd.read_parquet(out / "recordings.parquet")
    for text in recordings["warnings"]:
        lines = [line for line in text.splitlines() if line.startswith("EMG channel LG ")]
        assert len(lines) == 1 and '[model] channels = ["MG", "TA", "LG"]' in lines[0]
    assert "LG" in set(pd.read_parquet(out / "activations.parquet")["muscle"])
    assert set(pd.read_parquet(out / "evolved.parquet")["muscle"]) == {"MG", "TA"}
    assert "EMG channel LG is not one of the ankle task" in (out / "report.html").read_text()


def test_the_closed_loop_refuses_another_joint(tmp_path):
    config = tmp_path / "loop.toml"
    config.write_text('[model]\njoint = "ankle"\n[closed_loop]\nenabled = true\n')
    result = run_cli("run", tmp_path, "--out", tmp_path / "out", "--config", config)
    assert result.returncode == 2 and "closed loop drives the knee only" in result.stderr
    assert not (tmp_path / "out").exists()


def test_calibrating_another_joint_needs_its_own_torque(ankle_run, tmp_path):
    """The ankle study has no torque channel and the normative values are the knee's: both
    calibrations are refused in one line naming what is missing, nothing written."""
    study, _, _ = ankle_run
    result = run_cli("calibrate", study, "--out", tmp_path / "out", "--joint", "ankle")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "nothing to calibrate against" in result.stderr and "no normative values" in result.stderr
    normative = run_cli("calibrate", study, "--out", tmp_path / "out", "--joint", "ankle", "--normative")
    assert normative.returncode == 2 and normative.stderr.strip().startswith("synergysim: error: --normative:")
    assert "knee extension's, not the ankle's plantarflexion" in normative.stderr
    assert not (tmp_path / "out").exists()
