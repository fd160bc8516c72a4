"""The ``trials``, ``activations`` and ``synergies`` commands."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from synergysim.synthetic import write_study


class Done:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def run(capsys):
    """Run ``synergysim ARGS`` in this process through the console entry point (``main``)."""
    from synergysim.cli import main

    def invoke(*args):
        capsys.readouterr()
        with pytest.raises(SystemExit) as stopped:
            main([str(a) for a in args])
        captured = capsys.readouterr()
        return Done(stopped.value.code, captured.out, captured.err)

    return invoke


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    truth = write_study(out, subjects=2, angles=(0, 90), trials=3, seed=2)
    return out, truth


def test_trials_json(study_dir, run):
    out, truth = study_dir
    rec = truth["recordings"][0]
    done = run("trials", out / rec["file"], "--trials", "3", "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert len(document["trials"]) == 3
    for found, true in zip(document["trials"], rec["trials"]):
        assert set(found) >= {"start_s", "end_s", "centre_s"}
        assert abs(found["centre_s"] - true["centre_s"]) < 0.25
    text = run("trials", out / rec["file"], "--trials", "auto")
    assert text.returncode == 0 and "3 trial(s)" in text.stdout


def test_activations_json_and_csv(study_dir, tmp_path, run):
    out, truth = study_dir
    done = run("activations", out, "--trials", "3", "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert 40 < document["cutoff_hz"] < 250
    rows = document["activations"]
    assert len(rows) == 4 * 3 * 7 and all(0 <= r["activation"] <= 1 for r in rows)
    assert {"trial", "muscle", "activation"} <= set(rows[0])
    table_path = tmp_path / "table.csv"
    done = run("activations", out / truth["recordings"][1]["file"], "--method", "standard", "--out", table_path)
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(table_path)
    assert table["trial"].nunique() == 3 and (table["method"] == "standard").all()


def test_synergies_json(study_dir, run):
    out, _ = study_dir
    done = run("synergies", out, "--trials", "3", "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert [g["group"] for g in document["groups"]] == ["p1", "p2"]
    for group in document["groups"]:
        assert group["vaf"] >= 0.9 and 1 <= group["n_synergies"] <= 7
        assert len(group["weights"]) == group["n_synergies"]
    assert len(document["similarity"]) == 1


@pytest.mark.parametrize("args, names", [
    (["trials", "missing.csv"], "missing.csv"),
    (["activations", "missing_dir"], "missing_dir"),
    (["trials", "{file}", "--trials", "six"], "--trials"),
    (["synergies", "{dir}", "--vaf", "2"], "--vaf"),
])
def test_bad_input_is_one_line_and_exit_code_2(study_dir, args, names, run):
    out, truth = study_dir
    args = [a.format(file=out / truth["recordings"][0]["file"], dir=out) for a in args]
    done = run(*args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in done.stderr


@pytest.mark.parametrize("command", ["trials", "activations", "synergies"])
def test_help(command, run):
    done = run(command, "--help")
    assert done.returncode == 0 and "--trials" in done.stdout


def test_console_command_in_a_fresh_process(study_dir):
    out, truth = study_dir
    done = subprocess.run([sys.executable, "-m", "synergysim", "trials", str(out / "nothing.csv"), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip().count("\n") == 0 and "nothing.csv" in done.stderr


def test_activations_with_given_trial_times(study_dir, tmp_path, run):
    out, truth = study_dir
    rec = truth["recordings"][0]
    times = tmp_path / "times.csv"
    pd.DataFrame({"recording": [rec["file"]] * 2, "start_s": [t["start_s"] for t in rec["trials"][:2]],
                  "end_s": [t["end_s"] for t in rec["trials"][:2]]}).to_csv(times, index=False)
    done = run("activations", out / rec["file"], "--times", times, "--json")
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)["activations"]
    assert sorted({r["trial"] for r in rows}) == [1, 2]
    assert sorted({r["start_s"] for r in rows}) == [t["start_s"] for t in rec["trials"][:2]]
    done = run("activations", out / rec["file"], "--times", times, "--event", "x")
    assert done.returncode == 2 and "--times" in done.stderr
