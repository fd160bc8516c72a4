"""``activations --out`` where the table cannot be written: one line naming the path and the cause,
exit 2, and no partial file left behind."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

from helpers import mounted_tmpfs
from synergysim.cli import main


@pytest.fixture
def study_file(tmp_path, make_emg):
    recording, _ = make_emg(n_trials=4, trial_s=2.0, rest_s=2.0, seed=3)
    path = tmp_path / "p1_60deg.csv"
    header = ",".join(f'"{m}"' for m in ("Times", *recording.muscles))
    np.savetxt(path, np.column_stack([recording.times(), recording.emg.T]), delimiter=",", header=header,
               comments="", fmt="%.9g")
    return path


@pytest.fixture
def full_disk(tmp_path):
    folder = mounted_tmpfs(tmp_path / "full", "size=4k")
    yield folder
    subprocess.run(["umount", str(folder)], check=False)


@pytest.fixture
def read_only_disk(tmp_path):
    folder = mounted_tmpfs(tmp_path / "ro", "ro,size=64k")
    yield folder
    subprocess.run(["umount", str(folder)], check=False)


def _exit_2(args, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(args)
    captured = capsys.readouterr()
    assert stopped.value.code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("synergysim: error: "), captured.err
    return lines[0]


def test_a_full_disk_is_one_line_and_leaves_no_partial_table(study_file, full_disk, capsys):
    out = full_disk / "table.csv"
    line = _exit_2(["activations", str(study_file), "--trials", "4", "--out", str(out)], capsys)
    assert str(out) in line and "the disk is full" in line
    assert list(full_disk.iterdir()) == []  # neither the table nor its temporary file


def test_a_read_only_file_system_is_one_line(study_file, read_only_disk, capsys):
    out = read_only_disk / "table.csv"
    line = _exit_2(["activations", str(study_file), "--trials", "4", "--out", str(out)], capsys)
    assert str(out) in line and "read-only" in line


def test_a_folder_that_cannot_be_written_is_one_line(study_file, tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / "table.csv").write_text("the old table\n")
    out = locked / "table.csv"
    if os.geteuid() == 0:  # root writes anywhere a permission bit forbids: a file in the way of a folder does it
        out = tmp_path / "not_a_folder" / "table.csv"
        (tmp_path / "not_a_folder").write_text("")
    else:
        locked.chmod(0o555)
    try:
        line = _exit_2(["activations", str(study_file), "--trials", "4", "--out", str(out)], capsys)
    finally:
        locked.chmod(0o755)
    assert str(out) in line and "cannot write the table" in line
    assert (locked / "table.csv").read_text() == "the old table\n"  # the old file is kept whole
