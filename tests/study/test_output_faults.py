"""``run --out`` and ``model export --out`` where the output cannot be written (a read-only file
system, a full disk, a file in the way): exit 2 with one line naming the path and the cause, no
partial file, and a later ``--resume`` carries on from the units finished before the fault."""

from __future__ import annotations

import math
import os
import re
import subprocess

import pandas as pd
import pytest

from helpers import FAST_TOML, mounted_tmpfs
from synergysim.cli import main
from synergysim.report import read_tables

UNIT_LINE = re.compile(r"^synergysim: (recording|activations|trial|analyses) \d+/\d+ (\S+): (cached|computed)")


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """(study, config, OUT of an undisturbed run) of one subject at two angles."""
    from synergysim import run_study
    from synergysim.simulation import write_study

    base = tmp_path_factory.mktemp("tiny")
    write_study(base / "study", subjects=1, angles=(0, 60), trials=3, trial_s=2.0, rest_s=2.0, seed=4)
    config = base / "fast.toml"
    config.write_text(FAST_TOML)
    result = run_study(base / "study", config, out=base / "reference", progress="none")
    assert result.exit_code == 0
    return base / "study", config, base / "reference"


def _exit(args, capsys):
    """(exit code, stderr lines) of the console command run in this process."""
    with pytest.raises(SystemExit) as stopped:
        main([str(a) for a in args])
    return stopped.value.code, capsys.readouterr().err.strip().splitlines()


def _one_error_line(code, lines, *needles):
    assert code == 2, lines[-3:]
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and lines[-1] == errors[0] and errors[0].startswith("synergysim: error: "), lines[-3:]
    assert not any("Traceback" in line for line in lines)
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])
    return errors[0]


@pytest.fixture
def tmpfs(tmp_path):
    """A function mounting a tmpfs with the given options under tmp_path (unmounted afterwards)."""
    mounted = []

    def mount(name, options):
        mounted.append(mounted_tmpfs(tmp_path / name, options))
        return mounted[-1]

    yield mount
    for folder in mounted:
        subprocess.run(["umount", str(folder)], check=False)


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _assert_same_tables(out, reference):
    tables, expected = read_tables(out), read_tables(reference)
    assert sorted(tables) == sorted(expected)
    for name in expected:
        pd.testing.assert_frame_equal(tables[name], expected[name], obj=name)


def test_a_full_disk_is_one_line_no_partial_file_and_resume_carries_on(tiny_study, tmpfs, capsys):
    study, config, reference = tiny_study
    # room for the finished recording units (whole pages) and one page more: the next unit fills it
    pages = sum(math.ceil(p.stat().st_size / 4096) for p in (reference / "cache" / "recording").glob("*.npz"))
    disk = tmpfs("full", f"size={(pages + 1) * 4096}")
    out = disk / "out"
    code, lines = _exit(["run", study, "--out", out, "--config", config, "--quiet"], capsys)
    line = _one_error_line(code, lines, str(out), "the disk is full")
    assert "cannot write" in line
    left = _files(out)
    # no partial file: finished units and the figures written as their recordings finished
    assert left and all(re.fullmatch(r"cache/recording/[0-9a-f]+\.npz|figures/localisation/[^/]+\.npz", f)
                        for f in left), left
    assert not any(".tmp" in f for f in left)
    finished = [f for f in left if f.startswith("cache/recording/")]
    # more room, and --resume reuses the finished units and ends with the undisturbed run's tables
    subprocess.run(["mount", "-o", "remount,size=64m", str(disk)], check=True)
    code, lines = _exit(["run", study, "--out", out, "--config", config, "--verbose", "--resume"], capsys)
    assert code == 0, lines[-3:]
    cached = [m for m in map(UNIT_LINE.match, lines) if m and m[1] == "recording" and m[3] == "cached"]
    assert finished and len(cached) == len(finished)  # every finished unit reused
    _assert_same_tables(out, reference)


def test_a_read_only_file_system_is_one_line(tiny_study, tmpfs, capsys):
    study, config, _ = tiny_study
    disk = tmpfs("ro", "ro,size=64k")
    for out in (disk, disk / "out"):  # the folder itself, or one to create in it
        code, lines = _exit(["run", study, "--out", out, "--config", config, "--quiet"], capsys)
        _one_error_line(code, lines, str(out), "read-only")
    assert _files(disk) == []


def test_a_file_in_the_way_is_one_line_and_resume_carries_on_once_it_is_gone(tiny_study, tmp_path, capsys):
    study, config, reference = tiny_study
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    code, lines = _exit(["run", study, "--out", blocker / "out", "--config", config, "--quiet"], capsys)
    _one_error_line(code, lines, str(blocker / "out"), "cannot create the output folder", "a file is in the way")
    # a file where the run's figures/ folder goes: the first recording's figure cannot be written
    # (figures are written as their recordings finish); the finished units are not redone
    out = tmp_path / "out"
    out.mkdir()
    (out / "figures").write_text("in the way\n")
    code, lines = _exit(["run", study, "--out", out, "--config", config, "--quiet"], capsys)
    _one_error_line(code, lines, str(out / "figures"), "a file is in the way")
    assert not (out / "report.html").exists()
    finished = list((out / "cache" / "recording").glob("*.npz"))
    assert finished  # the recording whose figure could not be written had finished
    (out / "figures").unlink()
    code, lines = _exit(["run", study, "--out", out, "--config", config, "--verbose", "--resume"], capsys)
    assert code == 0, lines[-3:]
    cached = [m for m in map(UNIT_LINE.match, lines) if m and m[1] == "recording" and m[3] == "cached"]
    assert len(cached) == len(finished)  # nothing finished is redone
    _assert_same_tables(out, reference)
    assert (out / "report.html").is_file()


# ------------------------------------------------------------------------------ model export


def test_model_export_where_it_cannot_be_written_is_one_line_and_no_file(tmp_path, tmpfs, capsys):
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    cases = [(blocker / "knee.osim", "a file is in the way")]
    if os.geteuid() == 0:
        cases += [(tmpfs("ro", "ro,size=64k") / "knee.osim", "the file system is read-only"),
                  (tmpfs("full", "size=4k") / "knee.osim", "the disk is full")]
    for path, cause in cases:
        code, lines = _exit(["model", "export", "--out", path], capsys)
        _one_error_line(code, lines, str(path), cause)
        assert not path.exists()
        if path.parent.is_dir():
            assert _files(path.parent) == []  # no temporary file either
    if os.geteuid() != 0:
        pytest.skip("the read-only and full-disk cases need root to mount a small tmpfs (the file in the way passed)")


def test_model_export_keeps_an_old_file_whole_when_the_new_one_cannot_be_written(tmpfs, capsys):
    disk = tmpfs("small", "size=8k")
    old = disk / "knee.osim"
    old.write_text("<OpenSimDocument/>\n")  # the old model, small enough to fit; the new one is not
    code, lines = _exit(["model", "export", "--out", old], capsys)
    _one_error_line(code, lines, str(old), "the disk is full")
    assert old.read_text() == "<OpenSimDocument/>\n" and _files(disk) == ["knee.osim"]
