"""A run killed mid-way (SIGKILL) and started again with --resume redoes no finished unit and ends
with the tables of an uninterrupted run; a changed configuration invalidates only what depends on it."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import pandas as pd

from synergysim.report import read_tables

UNIT_LINE = re.compile(r"^synergysim: (recording|activations|trial|analyses) \d+/\d+ (\S+): (cached|computed|failed)")


def _units(stderr: str) -> dict[str, dict[str, set]]:
    """kind -> status -> unit ids, from the plain log lines of a run."""
    units: dict = {}
    for line in stderr.splitlines():
        match = UNIT_LINE.match(line)
        if match:
            kind, unit, status = match.groups()
            units.setdefault(kind, {}).setdefault(status, set()).add(unit)
    return units


def _run(*args):
    return subprocess.run([sys.executable, "-m", "synergysim", "run", *map(str, args), "--verbose"],
                          capture_output=True, text=True, timeout=600)


def _assert_same_tables(out_a, out_b):
    tables_a, tables_b = read_tables(out_a), read_tables(out_b)
    assert sorted(tables_a) == sorted(tables_b)
    for name in tables_a:
        pd.testing.assert_frame_equal(tables_a[name], tables_b[name], check_exact=True, obj=name)


def test_killed_run_resumes_without_redoing_finished_units(small_study, test_config, serial_run, tmp_path):
    study, out = small_study[0], tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "synergysim", "run", str(study), "--out", str(out),
                                "--config", str(test_config), "--verbose"],
                               stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    first_lines = []
    try:
        for line in process.stderr:
            first_lines.append(line)
            if sum(1 for l in first_lines if UNIT_LINE.match(l) and " trial " in l and "computed" in l) >= 3:
                process.send_signal(signal.SIGKILL)
                break
    finally:
        process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    before = _units("".join(first_lines))
    finished_trials = before["trial"]["computed"]
    assert len(before["recording"]["computed"]) == 4 and len(finished_trials) == 3
    assert not (out / "report.html").exists()

    resumed = _run(study, "--out", out, "--config", test_config, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    after = _units(resumed.stderr)
    assert after["recording"] == {"cached": before["recording"]["computed"]}
    assert after["activations"] == {"cached": {"study"}}
    assert not after["trial"]["computed"] & finished_trials, "a finished unit was computed again"
    assert finished_trials <= after["trial"]["cached"]
    assert len(after["trial"]["computed"] | after["trial"]["cached"]) == 12
    assert after["analyses"] == {"computed": {"study"}}
    _assert_same_tables(out, serial_run[1])
    assert not list(out.rglob("*.tmp")), "temporary files of the killed run left behind"

    # resuming a finished run redoes nothing and rewrites the same tables
    again = _run(study, "--out", out, "--config", test_config, "--resume")
    assert again.returncode == 0, again.stderr
    units = _units(again.stderr)
    assert {kind: set(statuses) for kind, statuses in units.items()} == {
        "recording": {"cached"}, "activations": {"cached"}, "trial": {"cached"}, "analyses": {"cached"}}
    _assert_same_tables(out, serial_run[1])

    # a changed option of a late stage reuses every unit; one of the trial stage redoes only trials
    changed = tmp_path / "changed.toml"
    assert 'data-key="leg picture"' in (out / "report.html").read_text()  # drawn by the page
    changed.write_text(test_config.read_text().replace("[report]", "[report]\nleg_picture = false")
                       + "\n[submaximal]\nratio = 0.5\n")
    rerun = _run(study, "--out", out, "--config", changed, "--resume")
    assert rerun.returncode == 0, rerun.stderr
    units = _units(rerun.stderr)
    assert set(units["recording"]) == set(units["activations"]) == set(units["trial"]) == {"cached"}
    assert units["analyses"] == {"computed": {"study"}}
    assert not pd.read_parquet(out / "submaximal.parquet")["submaximal"].any()  # nothing is below half
    assert not (out / "figures" / "leg.png").exists()  # no figure of an earlier run stays behind
    assert 'data-key="leg picture"' not in (out / "report.html").read_text()

    changed.write_text(test_config.read_text() + "\n[evolve]\nseed = 7\n")
    rerun = _run(study, "--out", out, "--config", changed, "--resume")
    assert rerun.returncode == 0, rerun.stderr
    units = _units(rerun.stderr)
    assert set(units["recording"]) == set(units["activations"]) == {"cached"}
    assert set(units["trial"]) == {"computed"} and len(units["trial"]["computed"]) == 12
    assert units["analyses"] == {"cached": {"study"}}  # same activations and torques: nothing to redo
    assert read_tables(out)["torques"].equals(read_tables(serial_run[1])["torques"])

    # a changed input file redoes its recording and the study-level activations; trials whose
    # activations did not change (a blank line added: same samples) are reused
    edited = "Supine/60deg/p1/p1_60deg.csv"
    with open(study / edited, "a") as stream:
        stream.write("\n")
    try:
        rerun = _run(study, "--out", out, "--config", changed, "--resume")
    finally:
        (study / edited).write_bytes((study / edited).read_bytes()[:-1])
    assert rerun.returncode == 0, rerun.stderr
    units = _units(rerun.stderr)
    assert units["recording"] == {"computed": {edited}, "cached": before["recording"]["computed"] - {edited}}
    assert units["activations"] == {"computed": {"study"}}
    assert set(units["trial"]) == {"cached"} and units["analyses"] == {"cached": {"study"}}
