"""The whole pipeline on a synthetic study with a ground truth (issue 6, "the demo study")."""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from synergysim.recording import CANONICAL_MUSCLES
from synergysim.study import load_config
from synergysim.study.store import TABLES, read_tables

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))
from browser import check_page, find_chromium  # noqa: E402


def _true_trials(truth):
    return {(r["file"], t["index"]): t for r in truth["recordings"] for t in r["trials"]}


def test_every_trial_found(serial_run, small_study):
    result, _ = serial_run
    truth_trials = _true_trials(small_study[1])
    trials = result.tables["trials"]
    assert len(trials) == len(truth_trials)
    for row in trials.itertuples():
        true = truth_trials[(row.recording, row.trial)]
        assert abs(row.centre_s - true["centre_s"]) < 0.25
        overlap = min(row.end_s, true["end_s"]) - max(row.start_s, true["start_s"])
        assert overlap >= 0.8 * (true["end_s"] - true["start_s"])


def test_torque_of_every_trial(serial_run, small_study):
    result, _ = serial_run
    torques = result.tables["torques"]
    assert sorted(zip(torques["recording"], torques["trial"])) == sorted(_true_trials(small_study[1]))
    # maximal-effort knee extension on an adult model: tens to a few hundred N·m, extension positive
    assert (torques["muscle_torque_nm"] > 10).all() and (torques["muscle_torque_nm"] < 400).all()
    contributions = result.tables["torque_muscles"].groupby(["recording", "trial"])["torque_nm"].sum()
    merged = torques.set_index(["recording", "trial"])["muscle_torque_nm"]
    np.testing.assert_allclose(contributions.loc[merged.index], merged, rtol=1e-6, atol=1e-6)


def test_submaximal_trials_of_the_ground_truth_are_flagged(serial_run, small_study):
    result, _ = serial_run
    expected = {key for key, trial in _true_trials(small_study[1]).items() if trial["submaximal"]}
    assert expected, "the synthetic study should plant sub-maximal trials"
    table = result.tables["submaximal"]
    flagged = {(row.recording, int(row.trial)) for row in table.itertuples() if row.submaximal}
    assert flagged == expected


def test_quadriceps_activation_falls_with_knee_angle(serial_run):
    correlations = serial_run[0].tables["correlations"]
    pooled = correlations[correlations["subject"] == "pooled"].set_index("muscle")
    for muscle in ("RF", "VL", "VM"):
        assert pooled.loc[muscle, "r"] < 0, muscle


def test_every_evolved_torque_within_two_percent(serial_run):
    result, _ = serial_run
    comparison = result.tables["comparison"]
    assert len(comparison) == len(result.tables["torques"])
    relative = (comparison["evolved_torque_nm"] - comparison["target_torque_nm"]).abs() / comparison["target_torque_nm"].abs()
    assert (relative <= 0.02).all(), comparison.loc[relative > 0.02, ["recording", "trial", "target_torque_nm", "evolved_torque_nm"]]
    evolved = result.tables["evolved"]
    assert set(evolved["muscle"]) == set(CANONICAL_MUSCLES)
    assert evolved["evolved"].between(0, 1).all() and np.isclose(evolved.groupby(["recording", "trial"])["evolved"].max(), 1).all()


def test_outputs_written(serial_run, small_study, test_config):
    result, out = serial_run
    assert result.exit_code == 0 and result.tables["failures"].empty
    on_disk = read_tables(out)
    for name in TABLES:
        assert (out / f"{name}.parquet").exists(), name
        assert (out / f"{name}.csv").exists(), name  # every table of this study is small
        pd.testing.assert_frame_equal(on_disk[name], result.tables[name].reset_index(drop=True), check_dtype=False)
    assert not list(out.rglob("*.tmp")), "temporary files left behind"
    provenance = json.loads((out / "provenance.json").read_text())
    for package in ("synergysim", "numpy", "pandas", "opensim", "pymoo", "dask", "distributed"):
        assert provenance["versions"][package], package
    assert provenance["started"] <= provenance["finished"]
    files = provenance["inputs"]["files"]
    study = small_study[0]
    assert sorted(files) == sorted(r["file"] for r in small_study[1]["recordings"])
    for name, digest in files.items():
        assert hashlib.sha256((study / name).read_bytes()).hexdigest() == digest
    # the full configuration, defaults included, written back: TOML that loads to the same thing
    written = tomllib.loads((out / "config.toml").read_text())
    assert written["report"]["dpi"] == 50 and written["evolve"]["generations"] == 20
    assert load_config(out / "config.toml") == load_config(test_config) == provenance["config"]


def test_python_api_returns_tables_and_figures(serial_run):
    from matplotlib.figure import Figure

    result, _ = serial_run
    assert all(isinstance(t, pd.DataFrame) for t in result.tables.values())
    for name in ("activations", "correlations", "torques", "natural_vs_evolved", "synergies", "spectrum"):
        assert isinstance(result.figures[name], Figure), name
    assert result.extras["cutoff_hz"] > 20


def test_report_opens_in_a_browser(serial_run, tmp_path):
    if find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    _, out = serial_run
    page = check_page(out / "report.html", tmp_path / "report.png")
    assert page["errors"] == []
    assert len(page["images"]) >= 10 and all(image["naturalWidth"] > 0 for image in page["images"]), page["images"]
    assert page["screenshot"].stat().st_size > 10_000
