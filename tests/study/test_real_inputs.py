"""A run over recordings as they come (issue 12): a workbook of several sheets, a file whose name
and folder disagree on the angle, a recording with no subject, recordings without rest (with and
without a torque channel), a C3D that crashes ezc3d; and the paper's method without RF, with
clipping counted or rescaled instead."""

from __future__ import annotations

import contextlib
import io
import shutil

import numpy as np
import pandas as pd
import pytest
from scipy.signal import butter, sosfilt

from helpers import FAST_TOML
from io_files import write_c3d
from synergysim.cli import main
from synergysim.recording import CANONICAL_MUSCLES

RATE_HZ = 2000.0
HOLDS_S = (3.0, 3.0, 3.0)  # the no-rest recordings: three holds with short pauses
PAUSE_S, LEAD_S = 0.6, 0.4


def _cli(args, capsys):
    """(exit code, stdout, stderr lines) of the console command run in this process."""
    with pytest.raises(SystemExit) as stopped:
        main([str(a) for a in args])
    captured = capsys.readouterr()
    return stopped.value.code, captured.out, captured.err.strip().splitlines()


def _write_leeds(path, emg, *, torque=None):
    """A Leeds CSV (``"Times","RF",...``, volts; a ``"Torque"`` column in N·m when given)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = {"Times": np.arange(emg.shape[1]) / RATE_HZ, **dict(zip(CANONICAL_MUSCLES, emg))}
    if torque is not None:
        columns["Torque"] = torque
    pd.DataFrame(columns).to_csv(path, index=False, float_format="%.9g")


def _without_rest(seed: int, *, torque: bool):
    """Seven muscles active throughout (60 % of the contraction level between the holds, so the EMG
    shows no rest), and a torque that rests at 2 N·m before, between and after the holds; returns
    (emg, torque or None, true spans)."""
    rng = np.random.default_rng(seed)
    total = 2 * LEAD_S + sum(HOLDS_S) + PAUSE_S * (len(HOLDS_S) - 1)
    t = np.arange(int(total * RATE_HZ)) / RATE_HZ
    level, spans, start = np.zeros(len(t)), [], LEAD_S
    for hold in HOLDS_S:
        spans.append((start, start + hold))
        level += np.clip(np.minimum(t - start, start + hold - t) / 0.3, 0, 1)
        start += hold + PAUSE_S
    sos = butter(4, [20, 450], btype="bandpass", fs=RATE_HZ, output="sos")
    emg = []
    for _ in CANONICAL_MUSCLES:
        carrier = sosfilt(sos, rng.standard_normal(len(t)))
        emg.append(200e-6 * (0.6 + 0.4 * level) * carrier / carrier.std())
    values = 2.0 + 40.0 * level + 0.05 * rng.standard_normal(len(t)) if torque else None
    return np.array(emg), values, spans


def _crashing_c3d(path):
    """A C3D whose ANALOG:USED parameter claims 143 dimensions: ezc3d reads past it and crashes
    (SIGSEGV; the file of tests/io/test_io_faults.py)."""
    from io_files import known_emg

    path.parent.mkdir(parents=True, exist_ok=True)
    write_c3d(path, labels=["RF", "VL"], units=["mV", "mV"], data=known_emg(2) * 1e3, rate_hz=RATE_HZ)
    data = bytearray(path.read_bytes())
    name = data.index(b"USED", 512)
    data[name + 4 + 3] = 143
    path.write_bytes(bytes(data))
    return path


@pytest.fixture(scope="module")
def varied_study(tmp_path_factory):
    """A study holding every variant, and the files that must fail (file -> words of the reason)."""
    from synergysim.io import read
    from synergysim.simulation import write_study

    base = tmp_path_factory.mktemp("varied")
    plain = base / "plain"
    write_study(plain, subjects=2, angles=(0, 60), trials=3, trial_s=2.0, rest_s=2.0, seed=5)
    root = base / "study"
    for rel in ("Supine/0deg/p1/p1_0deg.csv", "Supine/60deg/p1/p1_60deg.csv"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(plain / rel, root / rel)
    # the file name says 30 deg, its folder 60 deg
    (root / "Supine/60deg/p2").mkdir(parents=True)
    shutil.copy(plain / "Supine/60deg/p2/p2_60deg.csv", root / "Supine/60deg/p2/p2_30deg.csv")
    # a file whose path names no participant and whose name no subject
    (root / "Supine/60deg/loose").mkdir(parents=True)
    shutil.copy(plain / "Supine/60deg/p2/p2_60deg.csv", root / "Supine/60deg/loose/rec.csv")
    # a workbook of p3, one sheet per knee angle (the angle from the sheet's name), at half the rate
    book = root / "Seated/p3/book.xlsx"
    book.parent.mkdir(parents=True)
    with pd.ExcelWriter(book) as writer:
        for angle in (0, 60):
            recording = read(plain / f"Supine/{angle}deg/p2/p2_{angle}deg.csv")
            sheet = {"Time (s)": recording.times()[::2], **{f"{m} (V)": recording.channel(m)[::2]
                                                             for m in recording.muscles}}
            pd.DataFrame(sheet).to_excel(writer, sheet_name=f"{angle}deg", index=False)
    # no rest in the EMG: without a torque channel nothing gives a trial; with one its plateaus do
    emg, _, _ = _without_rest(1, torque=False)
    _write_leeds(root / "Supine/90deg/p1/p1_90deg.csv", emg)
    emg, torque, spans = _without_rest(2, torque=True)
    _write_leeds(root / "Supine/90deg/p5/p5_90deg.csv", emg, torque=torque)
    _crashing_c3d(root / "Supine/60deg/p4/p4_60deg.c3d")
    failing = {"Supine/60deg/p2/p2_30deg.csv": ("read", "the file name says 30 deg but the folder says 60 deg"),
               "Supine/90deg/p1/p1_90deg.csv": ("trials", "no trial found"),
               "Supine/60deg/p4/p4_60deg.c3d": ("read", "crashed")}
    config = base / "fast.toml"
    config.write_text(FAST_TOML)
    return root, config, failing, spans


@pytest.fixture(scope="module")
def varied_run(varied_study, tmp_path_factory):
    """``synergysim run`` over the varied study: (exit code, stderr lines, OUT)."""
    root, config, _, _ = varied_study
    out = tmp_path_factory.mktemp("varied_out") / "out"
    stderr = io.StringIO()  # a module fixture cannot take capsys
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()), \
            pytest.raises(SystemExit) as stopped:
        main(["run", str(root), "--out", str(out), "--config", str(config), "--verbose"])
    return stopped.value.code, stderr.getvalue().splitlines(), out


def test_the_run_finishes_the_rest_and_lists_each_bad_file_with_its_reason(varied_study, varied_run):
    _, _, failing, _ = varied_study
    code, stderr, out = varied_run
    assert code == 3, stderr[-5:]
    assert not any("Traceback" in line for line in stderr)
    failures = pd.read_csv(out / "failures.csv")
    assert sorted(failures["file"]) == sorted(failing)
    for row in failures.itertuples():
        stage, words = failing[row.file]
        assert row.stage == stage and words in row.reason, row
    # the recording with no trial says why and what to do, in the failures table and the report
    reason = failures.set_index("file").loc["Supine/90deg/p1/p1_90deg.csv", "reason"]
    assert "no torque or force channel" in reason and "--times" in reason and "--event" in reason
    report = (out / "report.html").read_text()
    for file in failing:
        assert file in report


def test_each_sheet_of_a_workbook_is_a_recording_of_its_own(varied_study, varied_run):
    _, _, out = varied_run
    recordings = pd.read_csv(out / "recordings.csv").set_index("recording")
    sheets = recordings[recordings["file"] == "Seated/p3/book.xlsx"]
    assert sorted(sheets.index) == ["Seated/p3/book.xlsx[0deg]", "Seated/p3/book.xlsx[60deg]"]
    assert sorted(sheets["sheet"]) == ["0deg", "60deg"]
    assert list(sheets.sort_index()["knee_angle_deg"]) == [0.0, 60.0]  # from the sheet's name
    assert set(sheets["subject"]) == {"p3"} and set(sheets["position"]) == {"Seated"}
    assert (sheets["n_trials"] == 3).all()
    activations = pd.read_parquet(out / "activations.parquet")
    assert set(activations.loc[activations["subject"] == "p3", "recording"]) == set(sheets.index)
    torques = pd.read_parquet(out / "torques.parquet")
    assert set(sheets.index) <= set(torques["recording"])
    # the two sheets are one file: its hash; and their OpenSim-file stems, figures are their own
    from synergysim.study.store import file_sha256

    assert set(sheets["sha256"]) == {file_sha256(varied_study[0] / "Seated/p3/book.xlsx")}
    figures = {p.name for p in (out / "figures" / "localisation").glob("Seated__p3__book.xlsx*.npz")}  # figure data
    assert figures == {"Seated__p3__book.xlsx[0deg].npz", "Seated__p3__book.xlsx[60deg].npz"}


def test_a_recording_without_a_subject_is_its_own_with_a_warning_in_the_table_and_report(varied_run):
    _, stderr, out = varied_run
    recordings = pd.read_csv(out / "recordings.csv", keep_default_na=False).set_index("recording")
    row = recordings.loc["Supine/60deg/loose/rec.csv"]
    assert row["subject"] == "Supine/60deg/loose/rec"
    assert "its own subject" in row["warnings"]
    assert (recordings.drop(index="Supine/60deg/loose/rec.csv")["warnings"] == "").all()
    assert any("Supine/60deg/loose/rec.csv" in line and "its own subject" in line for line in stderr)
    report = (out / "report.html").read_text()
    assert "Warnings (1)" in report and "its own subject" in report


def test_trials_from_the_torque_plateaus_are_marked_in_the_trials_table(varied_study, varied_run):
    spans = varied_study[3]
    _, _, out = varied_run
    trials = pd.read_csv(out / "trials.csv")
    held = trials[trials["recording"] == "Supine/90deg/p5/p5_90deg.csv"].sort_values("trial")
    assert list(held["localised_from"]) == ["torque"] * 3
    np.testing.assert_allclose(held["start_s"], [s for s, _ in spans], atol=0.3)
    np.testing.assert_allclose(held["end_s"], [e for _, e in spans], atol=0.3)
    assert set(trials.loc[trials["recording"] != "Supine/90deg/p5/p5_90deg.csv", "localised_from"]) == {"emg"}
    assert "the torque channel" in (out / "report.html").read_text()


def test_the_clipping_table_counts_the_clipped_activations_per_muscle(varied_run):
    _, _, out = varied_run
    clipping = pd.read_csv(out / "clipping.csv").set_index("muscle")
    activations = pd.read_parquet(out / "activations.parquet")
    counted = activations.groupby("muscle")["clipped"].sum().astype(int)
    assert clipping["n_clipped"].to_dict() == counted.to_dict()
    assert clipping["n"].to_dict() == activations.groupby("muscle")["ratio"].count().to_dict()
    assert clipping["n_clipped"].sum() > 0  # the synthetic VM exceeds RF in some trials
    assert (activations.loc[activations["clipped"], "ratio"] > 1).all()
    np.testing.assert_allclose(clipping["max_ratio"], activations.groupby("muscle")["ratio"].max()[clipping.index])
    report = (out / "report.html").read_text()
    total, clipped = int(clipping["n"].sum()), int(clipping["n_clipped"].sum())
    assert f"{clipped} of {total} activations had a ratio to the reference above 1 and were clipped" in report


def test_a_subject_table_groups_the_recording_and_its_warning_goes(varied_study, tmp_path, capsys):
    root, config, failing, _ = varied_study
    table = tmp_path / "subjects.csv"
    table.write_text("file,subject\nSupine/60deg/loose/rec.csv,p1\n")
    code, _, err = _cli(["run", root, "--out", tmp_path / "out", "--config", config, "--quiet",
                         "--subject", table], capsys)
    assert code == 3, err[-3:]
    recordings = pd.read_csv(tmp_path / "out" / "recordings.csv", keep_default_na=False).set_index("recording")
    assert recordings.loc["Supine/60deg/loose/rec.csv", "subject"] == "p1"
    assert (recordings["warnings"] == "").all()
    assert recordings.loc["Seated/p3/book.xlsx[0deg]", "subject"] == "p3"  # files the table does not name keep theirs
    written = (tmp_path / "out" / "config.toml").read_text()
    assert '"Supine/60deg/loose/rec.csv" = "p1"' in written  # the grouping itself, not the table's path


@pytest.mark.parametrize("table, words", [
    ("file,who\na.csv,p1\n", "needs the columns file and subject"),
    ("file,subject\na.csv,p1\na.csv,p2\n", "'a.csv' is given twice"),
])
def test_a_bad_subject_table_is_one_line_naming_it(varied_study, tmp_path, capsys, table, words):
    path = tmp_path / "subjects.csv"
    path.write_text(table)
    code, out, err = _cli(["run", varied_study[0], "--out", tmp_path / "out", "--subject", path], capsys)
    assert code == 2 and len(err) == 1 and out == ""
    assert err[0].startswith(f"synergysim: error: {path}: ") and words in err[0]
    assert not (tmp_path / "out").exists()


def test_the_old_subject_option_of_the_config_says_what_to_use(tmp_path):
    from synergysim.errors import InputError
    from synergysim.study import load_config

    path = tmp_path / "old.toml"
    path.write_text('[reading]\nsubject = "p1"\n')
    with pytest.raises(InputError, match=r"unknown option \[reading\] subject; use \[reading\] subjects"):
        load_config(path)


# --------------------------------------------------------------- the paper's method without RF


@pytest.fixture(scope="module")
def study_without_rf(tmp_path_factory):
    """One subject at two angles, recorded without RF."""
    from synergysim.simulation import write_study

    base = tmp_path_factory.mktemp("no_rf")
    write_study(base / "plain", subjects=1, angles=(0, 60), trials=3, trial_s=2.0, rest_s=2.0, seed=8)
    root = base / "study"
    for angle in (0, 60):
        rel = f"Supine/{angle}deg/p1/p1_{angle}deg.csv"
        (root / rel).parent.mkdir(parents=True)
        pd.read_csv(base / "plain" / rel).drop(columns=["RF"]).to_csv(root / rel, index=False, float_format="%.9g")
    config = base / "fast.toml"
    config.write_text(FAST_TOML)
    return root, config


def test_without_rf_the_default_reference_is_one_line_naming_the_option(study_without_rf, tmp_path, capsys):
    root, config = study_without_rf
    code, _, err = _cli(["run", root, "--out", tmp_path / "out", "--config", config, "--quiet"], capsys)
    assert code == 2 and err[-1].startswith("synergysim: error: ") and sum("error:" in line for line in err) == 1
    assert "[activations] reference_muscle" in err[-1] and "RF was not recorded" in err[-1]
    assert not any("Traceback" in line for line in err)


def test_the_paper_method_without_rf_normalises_to_the_given_muscle(study_without_rf, tmp_path, capsys):
    root, config = study_without_rf
    toml = tmp_path / "vl.toml"
    toml.write_text(config.read_text() + '[activations]\nreference_muscle = "VL"\n')
    code, _, err = _cli(["run", root, "--out", tmp_path / "out", "--config", toml, "--quiet"], capsys)
    assert code == 0, err[-3:]
    activations = pd.read_parquet(tmp_path / "out" / "activations.parquet")
    assert "RF" not in set(activations["muscle"])
    vl = activations[activations["muscle"] == "VL"]
    assert vl["ratio"].max() == pytest.approx(1.0)  # VL's strongest trial is the reference
    # every muscle's ratio is its feature over that one reference
    reference = vl.loc[vl["ratio"].idxmax(), "feature"]
    np.testing.assert_allclose(activations["ratio"], activations["feature"] / reference, rtol=1e-9)
    clipped = activations["ratio"] > 1
    np.testing.assert_array_equal(activations["clipped"], clipped)
    np.testing.assert_allclose(activations["activation"], np.minimum(activations["ratio"], 1.0))


def test_without_clipping_a_subject_is_rescaled_by_its_largest_ratio(study_without_rf, tmp_path, capsys):
    root, config = study_without_rf
    code, _, err = _cli(["run", root, "--out", tmp_path / "out", "--config", config, "--quiet", "--reference", "VL",
                         "--no-clip"], capsys)
    assert code == 0, err[-3:]
    out = tmp_path / "out"
    activations = pd.read_parquet(out / "activations.parquet")
    largest = activations["ratio"].max()
    assert largest > 1  # the premise: some muscle exceeds VL's reference
    assert not activations["clipped"].any() and activations["activation"].max() == pytest.approx(1.0)
    np.testing.assert_allclose(activations["activation"], activations["ratio"] / largest, rtol=1e-9)
    assert (pd.read_csv(out / "clipping.csv")["n_clipped"] == 0).all()
    report = (out / "report.html").read_text()
    assert "No activation was clipped" in report and "divided by that ratio" in report
    written = (out / "config.toml").read_text()  # the options given on the command line are the run's
    assert 'reference_muscle = "VL"' in written and "clip = false" in written
