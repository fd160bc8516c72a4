"""The ``[closed_loop]`` stage of a run (issue 11, item 4) and its report section.

A tiny synthetic study (1 subject x 2 angles x 2 trials, the fast static-optimisation search, no
leg picture) run without the stage and with it (a tiny CMA-ES budget, 0.3 s holds): off by
default nothing changes; on, both tables are written with their columns, the hold is sampled at
least every 10 ms, the fitted drive reproduces the study's activations better than no drive (the
zero-drive error checked against a closed-loop run of our own), a resumed run redoes nothing, and
the report carries the section with its figures.
"""

from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest

from synergysim.recording import CANONICAL_MUSCLES

#: Shared by both runs: the fast search, small figures, no leg picture.
BASE = {"evolve": {"solver": "static-opt"}, "report": {"dpi": 40, "leg_picture": False}}
#: The stage, as small as it gets: a few closed-loop runs of 0.3 s per angle.
CLOSED_LOOP = {"enabled": True, "duration_s": 0.3, "evaluations": 12, "seed": 2, "across_angles": [0],
               "across_fit_angle": 60}
ANGLES = (0, 60)
FIT_COLUMNS = ["subject", "knee_angle_deg", *CANONICAL_MUSCLES, "rmse", "zero_drive_rmse", "evaluations", "converged",
               *(f"target_{m}" for m in CANONICAL_MUSCLES), *(f"fitted_{m}" for m in CANONICAL_MUSCLES)]
SERIES_COLUMNS = ["subject", "angle_deg", "time_s", "knee_angle_deg", "knee_torque_nm",
                  *(f"activation_{m}" for m in CANONICAL_MUSCLES), *(f"mn_rate_hz_{m}" for m in CANONICAL_MUSCLES)]


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    from synergysim.simulation import write_study

    folder = tmp_path_factory.mktemp("closed_loop_study") / "tiny"
    write_study(folder, subjects=1, angles=ANGLES, trials=2, seed=3)
    return folder


@pytest.fixture(scope="module")
def run_off(tiny_study, tmp_path_factory):
    from synergysim import run_study

    out = tmp_path_factory.mktemp("closed_loop_off") / "out"
    return run_study(tiny_study, BASE, out=out, progress="none"), out


@pytest.fixture(scope="module")
def run_on(tiny_study, tmp_path_factory):
    from synergysim import run_study

    out = tmp_path_factory.mktemp("closed_loop_on") / "out"
    return run_study(tiny_study, {**BASE, "closed_loop": CLOSED_LOOP}, out=out, progress="none"), out


def test_the_stage_is_off_by_default(run_off):
    result, out = run_off
    assert result.config["closed_loop"]["enabled"] is False
    assert not any(name.startswith("closed_loop") for name in result.tables)
    assert not list(out.glob("closed_loop*"))
    assert "closed_loop" not in result.provenance["cache"]
    assert 'id="closed_loop"' not in (out / "report.html").read_text()
    assert 'href="#closed_loop"' not in (out / "report.html").read_text()


def test_the_stage_leaves_the_other_tables_unchanged(run_off, run_on):
    off, on = run_off[0], run_on[0]
    assert set(on.tables) - set(off.tables) == {"closed_loop_fit", "closed_loop_series", "closed_loop_across_angles"}
    for name in ("activations", "torques", "evolved", "comparison", "synergies"):
        pd.testing.assert_frame_equal(on.tables[name], off.tables[name], check_like=True)


def test_both_tables_are_written_with_their_columns(run_on):
    result, out = run_on
    fit, series = result.tables["closed_loop_fit"], result.tables["closed_loop_series"]
    assert list(fit.columns) == FIT_COLUMNS
    assert list(series.columns) == SERIES_COLUMNS
    assert fit["knee_angle_deg"].tolist() == [float(a) for a in ANGLES]
    assert set(fit["subject"]) == {"all"}
    assert (fit["evaluations"] <= CLOSED_LOOP["evaluations"]).all()  # the budget bounds every run, the sweep too
    for name in CANONICAL_MUSCLES:
        assert fit[name].between(0, 1).all()
    across = result.tables["closed_loop_across_angles"]
    assert [(a, f) for a, f in zip(across["angle_deg"], across["afferents"])] == [(0.0, True), (0.0, False),
                                                                                   (60.0, True), (60.0, False)]
    assert across["is_fit_angle"].tolist() == [False, False, True, True]
    for name, table in (("closed_loop_fit", fit), ("closed_loop_series", series), ("closed_loop_across_angles", across)):
        pd.testing.assert_frame_equal(pd.read_parquet(out / f"{name}.parquet"), table)
        assert len(pd.read_csv(out / f"{name}.csv")) == len(table)


def test_the_holds_are_sampled_at_least_every_10_ms(run_on):
    series = run_on[0].tables["closed_loop_series"]
    assert sorted(series["angle_deg"].unique()) == [float(a) for a in ANGLES]
    for angle, part in series.groupby("angle_deg"):
        times = part["time_s"].to_numpy()
        assert times[0] == 0.0 and times[-1] == pytest.approx(CLOSED_LOOP["duration_s"])
        assert np.diff(times).max() <= 0.010 + 1e-9
        assert np.allclose(part["knee_angle_deg"], angle, atol=1e-6)  # held
    assert (series["knee_torque_nm"].groupby(series["angle_deg"]).last() > 0).all()  # the drive extends the knee


def test_the_fitted_drive_beats_no_drive(run_on):
    """Known-answer-ish: the fitted drive's closed-loop activations are closer to the study's mean
    activations than those of no drive, whose error a closed-loop run of our own reproduces."""
    from synergysim.closed_loop import run_closed_loop
    from synergysim.closed_loop.fit import activation_targets
    from synergysim.study.stages import knee_model

    result = run_on[0]
    fit = result.tables["closed_loop_fit"]
    assert (fit["rmse"] < fit["zero_drive_rmse"]).all()
    targets = activation_targets(result.tables["activations"])
    row = fit.iloc[-1]
    target = targets.loc[row["knee_angle_deg"]]
    assert [row[f"target_{m}"] for m in CANONICAL_MUSCLES] == pytest.approx([target[m] for m in CANONICAL_MUSCLES])
    model = knee_model(result.config["model"])
    unforced = run_closed_loop(model, row["knee_angle_deg"], duration_s=CLOSED_LOOP["duration_s"], drive={},
                               seed=CLOSED_LOOP["seed"]).summary["activations"]
    zero_rmse = np.sqrt(np.mean([(unforced[m] - target[m]) ** 2 for m in CANONICAL_MUSCLES]))
    assert row["zero_drive_rmse"] == pytest.approx(zero_rmse, rel=1e-9)
    assert row["rmse"] < zero_rmse
    # the stored hold is the fit's best run: its last 200 ms give the fitted activations
    series = result.tables["closed_loop_series"]
    part = series[(series["angle_deg"] == row["knee_angle_deg"]) & (series["time_s"] > CLOSED_LOOP["duration_s"] - 0.2 + 1e-9)]
    assert [part[f"activation_{m}"].mean() for m in CANONICAL_MUSCLES] == pytest.approx(
        [row[f"fitted_{m}"] for m in CANONICAL_MUSCLES])


def test_a_resumed_run_redoes_nothing_and_the_stage_turned_off_leaves_nothing(run_on, tiny_study, tmp_path):
    from synergysim import run_study

    first, out = run_on
    folder = tmp_path / "out"
    shutil.copytree(out, folder)
    again = run_study(tiny_study, {**BASE, "closed_loop": CLOSED_LOOP}, out=folder, resume=True, progress="none")
    assert again.provenance["cache"]["closed_loop"] == {"cached": 1, "computed": 0}
    for name in ("closed_loop_fit", "closed_loop_series"):
        pd.testing.assert_frame_equal(again.tables[name], first.tables[name])
    # the stage turned off: its tables of the earlier run go, the report loses the section
    off = run_study(tiny_study, BASE, out=folder, resume=True, progress="none")
    assert "closed_loop" not in off.provenance["cache"]
    assert not list(folder.glob("closed_loop*")) and not list((folder / "figures").glob("closed_loop*"))
    assert 'id="closed_loop"' not in (folder / "report.html").read_text()


def test_the_cache_key_follows_the_inputs_and_the_section(run_on):
    from synergysim.study.closed_loop_stage import cache_key

    config = run_on[0].config
    key = cache_key("table", config, "model")
    assert cache_key("table", config, "model") == key
    assert cache_key("other table", config, "model") != key
    assert cache_key("table", config, "other model") != key
    changed = {**config, "closed_loop": {**config["closed_loop"], "evaluations": 9}}
    assert cache_key("table", changed, "model") != key


def test_the_report_has_the_section_and_its_figures(run_on):
    from synergysim.report.closed_loop_section import SECTION

    out = run_on[1]
    page = (out / "report.html").read_text()
    start = page.index(f'<h2 id="{SECTION[0]}">')
    section = page[start:page.index("<h2", start + 1)]
    assert SECTION[1] in section
    assert section.count('<img src="data:image/png;base64,') == 3
    assert 'alt="closed loop holds"' in section and 'alt="closed loop inputs"' in section
    assert 'alt="closed loop across angles"' in section and "One drive across knee angles" in section
    assert "Fitted inputs by knee angle" in section and "zero_drive_rmse" in section and "feedback_share" in section
    assert not list((out / "figures").glob("closed_loop*.png"))  # drawn into the page; files on request ([report] figures)


def test_the_report_is_written_again_from_the_tables_alone(run_on, tmp_path):
    """An old folder without the figures: the section draws them from the stored tables, in a
    process that imports neither NEST nor the closed loop nor the study."""
    import subprocess
    import sys

    folder = tmp_path / "old"
    shutil.copytree(run_on[1], folder, ignore=shutil.ignore_patterns("figures", "cache", "report.html"))
    code = ("import sys; from synergysim.report import write_report; write_report(sys.argv[1]); "
            "print(sorted(m for m in sys.modules if m == 'nest' or m.startswith(('synergysim.closed_loop', "
            "'synergysim.study'))))")
    done = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
    page = (folder / "report.html").read_text()
    start = page.index('<h2 id="closed_loop">')
    assert page[start:page.index("<h2", start + 1)].count("data:image/png;base64,") == 3
    nav = page[page.index("<nav>"):page.index("</nav>")]  # linked from the top, after the synergies
    assert nav.index('href="#synergies"') < nav.index('href="#closed_loop"') < nav.index('href="#leg"')


@pytest.mark.parametrize(("options", "message"), [
    ({"angles": [45]}, "[closed_loop] angles: no activations at 45 deg"),
    ({"step_ms": 0.5}, "[closed_loop] step_ms"),
    ({"inputs": ["extensor", "glutes"]}, "[closed_loop] inputs: unknown drive 'glutes'"),
    ({"evaluations": 1}, "[closed_loop] evaluations"),
    ({"step_ms": 0}, "[closed_loop] step_ms: must lie in [1, 20]"),
    ({"duration_s": 0.1}, "[closed_loop] duration_s: must lie in [0.2, 600]"),
    ({"across_angles": [0]}, "[closed_loop] across_fit_angle: required with across_angles"),
    ({"across_fit_angle": 60}, "[closed_loop] across_fit_angle: given without across_angles"),
    ({"across_angles": [0], "across_fit_angle": 45}, "[closed_loop] across_fit_angle: the EMG has no activations at 45"),
    ({"across_spindle_reference": "tonic"}, "[closed_loop] across_spindle_reference: allowed values"),
    ({"ftol": 0}, "[closed_loop] ftol: must lie in"),
])
def test_bad_options_name_the_section(run_on, options, message):
    from synergysim.errors import InputError
    from synergysim.study.closed_loop_stage import closed_loop_tables

    result = run_on[0]
    with pytest.raises(InputError) as caught:
        closed_loop_tables(result.tables["activations"], result.config["model"], **{"duration_s": 0.2,
                                                                                       "evaluations": 8, **options})
    assert str(caught.value).startswith(message)


def test_a_bad_scope_is_refused_when_the_configuration_is_read():
    from synergysim.errors import InputError
    from synergysim.study.config import load_config

    with pytest.raises(InputError, match=r"\[closed_loop\] scope: allowed values are 'all', 'subject'"):
        load_config(None, overrides={"closed_loop": {"scope": "everyone"}})


def test_scope_subject_fits_each_subject_and_per_muscle_inputs_get_columns(run_on):
    """Two subjects (the study's one, and a copy with other activations) at one angle, with a
    per-muscle input: one row per subject, each input a column, each hold its own."""
    from synergysim.study.closed_loop_stage import closed_loop_tables

    result = run_on[0]
    activations = result.tables["activations"]
    other = activations.assign(subject="copy", activation=activations["activation"] * 0.5)
    tables = closed_loop_tables(pd.concat([activations, other], ignore_index=True), result.config["model"],
                                angles=[60], scope="subject", inputs=["extensor", "VL"], duration_s=0.2,
                                evaluations=8, workers=1)
    fit, series = tables["closed_loop_fit"], tables["closed_loop_series"]
    assert list(fit.columns[:6]) == ["subject", "knee_angle_deg", "extensor", "VL", "rmse", "zero_drive_rmse"]
    assert sorted(fit["subject"]) == sorted({"copy", str(activations["subject"].iloc[0])})
    assert fit["knee_angle_deg"].tolist() == [60.0, 60.0]
    assert set(series["subject"]) == set(fit["subject"]) and set(series["angle_deg"]) == {60.0}


def test_step_ms_0_is_refused_before_the_run_starts(tiny_study, tmp_path):
    """Issue 20: ``[closed_loop] step_ms = 0`` used to be refused only after the whole run, with 47
    files written. :func:`check_options` refuses it from the section alone."""
    from synergysim.errors import InputError
    from synergysim.study.closed_loop_stage import check_options

    with pytest.raises(InputError, match=r"^\[closed_loop\] step_ms: must lie in \[1, 20\]"):
        check_options({"enabled": True, "step_ms": 0})
    with pytest.raises(InputError, match=r"\[closed_loop\] step_ms: .*multiple of"):
        check_options({"step_ms": 1.05})
    with pytest.raises(InputError, match=r"\[closed_loop\] tolerance: unknown option"):
        check_options({"tolerance": 0.1})
    assert check_options({"inputs": "RF, vasti", "across_angles": [20, 60]}) == {"inputs": ["RF", "vasti"],
                                                                               "across_angles": [20.0, 60.0]}


def test_the_declared_options_are_the_stages_parameters_and_the_configurations_defaults():
    """One table (OPTIONS) for the keys, their defaults and the configuration's defaults."""
    from synergysim.study.closed_loop_stage import OPTIONS, check_options
    from synergysim.study.config import default_config

    section = default_config()["closed_loop"]
    assert set(section) == set(OPTIONS)
    for key, (_, _, default, doc) in OPTIONS.items():
        assert section[key] == default, key
        assert doc
    assert check_options(section) == section  # the defaults pass their own checks
