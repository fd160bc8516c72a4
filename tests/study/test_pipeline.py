"""The whole pipeline on a synthetic study with a ground truth (issue 6, "the demo study")."""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from synergysim.recording import CANONICAL_MUSCLES
from synergysim.study import load_config
from synergysim.report import read_tables
from synergysim.study.store import TABLES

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
    pyproject = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    dependencies = [re.match(r"[A-Za-z0-9._-]+", d).group(0) for d in pyproject["project"]["dependencies"]]
    assert len(dependencies) >= 15
    for package in ("synergysim", *dependencies):
        assert provenance["versions"][package], package  # every dependency of pyproject.toml, installed
    assert provenance["python"] and provenance["execution"] == {"mode": "serial"}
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
    page = check_page(out / "report.html", tmp_path / "report.png",
                      evaluate='[Object.keys(window.synergysimCharts), document.querySelectorAll("svg.leg polyline").length]')
    assert page["errors"] == []
    assert all(image["naturalWidth"] > 0 for image in page["images"]), page["images"]
    charts, leg_lines = page["value"]
    assert {"torques:p1", "activations:RF", "spectrum", "correlations", "synergies:vaf"} <= set(charts)
    assert leg_lines > 7  # the leg picture (an SVG): its bones and muscle paths
    assert page["screenshot"].stat().st_size > 10_000


def test_vaf_curve_covers_every_number_of_synergies(serial_run, test_config):
    """The VAF of 1..7 synergies per scope (not only up to the chosen number), the chosen number
    the smallest reaching the threshold, and the report's VAF panel on integer ranks 1..7."""
    result, _ = serial_run
    curve, synergies = result.tables["synergy_vaf"], result.tables["synergies"]
    threshold = result.config["synergies"]["vaf_threshold"]
    assert set(curve["scope"]) == {"pooled", "p1", "p2"}
    for scope, part in curve.groupby("scope"):
        part = part.sort_values("n_synergies")
        assert part["n_synergies"].tolist() == list(range(1, len(CANONICAL_MUSCLES) + 1)), scope
        assert part["vaf"].iloc[-1] > 0.999  # as many synergies as muscles reconstruct the matrix
        assert (np.diff(part["vaf"]) > -1e-3).all(), scope  # more synergies never explain much less
        chosen = int(part.loc[part["chosen"], "n_synergies"].item())
        assert chosen == int(part.loc[part["vaf"] >= threshold, "n_synergies"].min()), scope
        assert set(synergies.loc[synergies["scope"] == scope, "n_synergies"]) == {chosen}
    vaf_axis = result.figures["synergies"].axes[-1]
    assert [int(t) for t in vaf_axis.get_xticks()] == list(range(1, 8))
    low, high = vaf_axis.get_ylim()
    assert low < threshold < high and high <= 1.01
    assert any(np.allclose(line.get_ydata(), threshold) for line in vaf_axis.get_lines())


def test_each_stage_callable_on_its_own(serial_run, small_study):
    """The unit functions reproduce the run's rows when called directly (the Python API's stages)."""
    from synergysim.study import stages

    result, _ = serial_run
    study = small_study[0]
    config = result.config
    rel = "Supine/60deg/p2/p2_60deg.csv"
    unit = stages.recording_unit(str(study / rel), str(study), {**stages.recording_config(config), "report": {"dpi": 40}})
    trials = result.tables["trials"]
    expected = trials[trials["recording"] == rel].reset_index(drop=True)
    pd.testing.assert_frame_equal(pd.DataFrame(unit["trials"]), expected, check_dtype=False)
    activations = result.tables["activations"]
    part = activations[(activations["recording"] == rel) & (activations["trial"] == 2)]
    payload = {"recording": rel, "subject": "p2", "knee_angle_deg": 60.0, "position": part["position"].iloc[0],
               "trial": 2, "activations": dict(zip(part["muscle"], part["activation"]))}
    unit = stages.trial_unit(payload, {k: config[k] for k in ("model", "torque", "evolve")})
    torques = result.tables["torques"]
    row = torques[(torques["recording"] == rel) & (torques["trial"] == 2)].iloc[0]
    assert unit["torques"][0]["muscle_torque_nm"] == row["muscle_torque_nm"]
    comparison = result.tables["comparison"]
    assert unit["comparison"][0]["evolved_torque_nm"] == comparison[
        (comparison["recording"] == rel) & (comparison["trial"] == 2)]["evolved_torque_nm"].item()


def test_counter_torque_protocol_on_request(tmp_path):
    """``[torque] method = "both"``: the paper's counter-torque protocol beside the static torque of
    every trial, agreeing with it (tests/protocol: within 3 %), counter torque = muscles + gravity."""
    from synergysim import run_study
    from synergysim.simulation import write_study

    study = tmp_path / "study"
    write_study(study, subjects=1, angles=(60,), trials=3, seed=4)
    result = run_study(study, {"torque": {"method": "both"}, "evolve": {"solver": "static-opt"},
                               "report": {"dpi": 30, "leg_picture": False}}, progress="none")
    torques = result.tables["torques"]
    assert sorted(torques["method"].value_counts().items()) == [("counter-torque", 3), ("static", 3)]
    wide = torques.pivot(index="trial", columns="method", values="muscle_torque_nm")
    np.testing.assert_allclose(wide["counter-torque"], wide["static"], rtol=0.03)
    protocol = torques[torques["method"] == "counter-torque"]
    np.testing.assert_allclose(protocol["counter_torque_nm"], protocol["muscle_torque_nm"] + protocol["gravity_moment_nm"],
                               atol=1e-6)
    assert torques.loc[torques["method"] == "static", "counter_torque_nm"].isna().all()
    # the evolved patterns reproduce the static torque (the first method), one per trial
    assert len(result.tables["comparison"]) == 3
    np.testing.assert_allclose(result.tables["comparison"]["target_torque_nm"].to_numpy(),
                               wide["static"].to_numpy())


def _trial_activations(activations, recording, trial) -> dict:
    part = activations[(activations["recording"] == recording) & (activations["trial"] == trial)]
    return {str(m): float(a) for m, a in zip(part["muscle"], part["activation"])}


def test_each_comparison_compares_the_trial_natural_and_evolved_patterns(serial_run):
    """Per trial and run: the natural pattern is the trial's activations (muscles not recorded 0),
    the target its torque, and the similarity that of the two patterns in the evolved table."""
    from synergysim.evolve import cosine_similarity

    result, _ = serial_run
    evolved, comparison, torques = result.tables["evolved"], result.tables["comparison"], result.tables["torques"]
    for row in comparison.itertuples():
        part = evolved[(evolved["recording"] == row.recording) & (evolved["trial"] == row.trial) & (evolved["run"] == row.run)]
        part = part.set_index("muscle").loc[list(CANONICAL_MUSCLES)]
        recorded = _trial_activations(result.tables["activations"], row.recording, row.trial)
        natural = np.array([recorded.get(m, 0.0) for m in CANONICAL_MUSCLES])
        assert part["natural"].to_numpy() == pytest.approx(natural)
        assert part["difference"].to_numpy() == pytest.approx((part["evolved"] - part["natural"]).to_numpy())
        assert row.cosine_similarity == pytest.approx(cosine_similarity(natural, part["evolved"].to_numpy()))
        torque = torques[(torques["recording"] == row.recording) & (torques["trial"] == row.trial)]["muscle_torque_nm"]
        assert row.target_torque_nm == torque.iloc[0]


def test_the_run_stores_the_leg_geometry_and_the_muscle_map(serial_run):
    """The report's leg is the strongest trial's, its geometry the model's, computed by the run and
    stored (the report draws it without the model); provenance records which channels drive which
    model muscles."""
    from synergysim.study import stages

    result, out = serial_run
    leg = json.loads((out / "leg_geometry.json").read_text())
    torques = result.tables["torques"]
    strongest = torques.loc[torques["muscle_torque_nm"].idxmax()]
    assert (leg["recording"], leg["trial"]) == (strongest["recording"], int(strongest["trial"]))
    assert leg["counter_torque_nm"] == pytest.approx(strongest["muscle_torque_nm"] + strongest["gravity_moment_nm"])
    model = stages.knee_model(result.config["model"])
    activations = _trial_activations(result.tables["activations"], leg["recording"], leg["trial"])
    assert leg["geometry"] == json.loads(json.dumps(model.leg_geometry(leg["knee_angle_deg"], activations)))
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["model"]["source"] == "built"
    assert provenance["model"]["muscle_map"] == json.loads(json.dumps(model.muscle_map.to_dict()))


def test_every_trial_is_written_as_opensim_files(serial_run):
    """OUT/opensim/<recording stem>_trial<k>_controls.sto (every model muscle's activation) and
    _coordinates.mot (the knee angle, the model's coordinate in degrees) for each trial."""
    import math

    from synergysim.study import stages

    result, out = serial_run
    trials = result.tables["trials"]
    stems = [f"{Path(r).stem}_trial{t}" for r, t in zip(trials["recording"], trials["trial"])]
    assert sorted(p.name for p in (out / "opensim").iterdir()) == sorted(
        f"{stem}_{ending}" for stem in stems for ending in ("controls.sto", "coordinates.mot"))
    model = stages.knee_model(result.config["model"])
    for row, stem in list(zip(trials.itertuples(), stems))[:3]:
        expected = model.model_activations(_trial_activations(result.tables["activations"], row.recording, row.trial))
        columns, values = _storage_row(out / "opensim" / f"{stem}_controls.sto")
        assert columns == list(model.model_muscles)
        assert values == pytest.approx([expected[m] for m in columns], abs=1e-7)
        columns, values = _storage_row(out / "opensim" / f"{stem}_coordinates.mot")
        angle = math.degrees(model.coordinate_value(row.knee_angle_deg))
        assert values[columns.index(model.knee_coordinate)] == pytest.approx(angle, abs=1e-6)


def _storage_row(path) -> tuple[list[str], list[float]]:
    """Column labels (without time) and first row of an OpenSim storage file."""
    lines = [line for line in path.read_text().split("endheader", 1)[1].splitlines() if line.strip()]
    return lines[0].split()[1:], [float(v) for v in lines[1].split()[1:]]


def test_a_failed_trial_keeps_what_was_done(serial_run):
    """A trial the model rejects fails at the torque; one whose search fails keeps its torques and
    OpenSim files; ``[model] opensim_files = false`` writes none."""
    import copy

    from synergysim.study import stages

    result, _ = serial_run
    config = {k: copy.deepcopy(result.config[k]) for k in ("model", "torque", "evolve")}
    rel = "Supine/60deg/p2/p2_60deg.csv"
    payload = {"recording": rel, "subject": "p2", "knee_angle_deg": 60.0, "position": "Supine", "trial": 2,
               "activations": _trial_activations(result.tables["activations"], rel, 2)}
    outside = stages.trial_unit({**payload, "knee_angle_deg": 150.0}, config)
    assert outside["failure"]["stage"] == "torque" and "150" in outside["failure"]["reason"]
    config["evolve"]["generations"] = 0
    unit = stages.trial_unit(payload, config)
    assert unit["failure"]["stage"] == "evolve" and "at least 1" in unit["failure"]["reason"]
    assert len(unit["torques"]) == 1 and set(unit["opensim_files"]) == {"controls.sto", "coordinates.mot"}
    config["evolve"]["solver"], config["model"]["opensim_files"] = "static-opt", False
    unit = stages.trial_unit(payload, config)
    assert "failure" not in unit and "opensim_files" not in unit


def test_a_muscle_map_in_the_config_reaches_the_model_and_provenance(tmp_path):
    """``[model.muscle_map]`` in the study's TOML overrides the default rule; the model description
    that provenance records shows it."""
    from synergysim.study import stages

    path = tmp_path / "study.toml"
    path.write_text('[model.muscle_map]\nvas_lat_r = ["VL", "VM"]\n')
    config = load_config(path)
    description = stages.model_description(config["model"])
    assert description["muscle_map"]["vas_lat_r"]["channels"] == ["VL", "VM"]
    assert description["muscle_map"]["vas_med_r"]["channels"] == ["VM"]


def test_active_torque_is_the_torque_minus_the_torque_at_rest(serial_run, knee_model):
    """Issue 18: like with like with a dynamometer's plateau minus rest: each trial's
    ``active_torque_nm`` is its muscle torque minus the model's torque with every channel at 0 in
    the same posture (the passive force of the whole knee's muscles)."""
    from synergysim.protocol import isometric_knee_torque

    result, _ = serial_run
    torques = result.tables["torques"]
    assert list(torques.columns).index("active_torque_nm") == list(torques.columns).index("muscle_torque_nm") + 1
    for angle, part in torques.groupby("knee_angle_deg"):
        rest = isometric_knee_torque(knee_model, float(angle), {}, include_gravity=False).knee_torque_nm
        np.testing.assert_allclose(part["active_torque_nm"], part["muscle_torque_nm"] - rest, rtol=1e-9, atol=1e-9)
        assert abs(rest) > 1e-3  # the rest torque is not nothing: passive fibres and minimum activations
