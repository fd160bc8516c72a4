"""The results store: atomic writes, Parquet + CSV tables, the unit cache."""

from __future__ import annotations

import errno
import os
import struct

import pandas as pd
import pytest

from synergysim.errors import InputError

from synergysim.report import read_table
from synergysim.study import store


def test_atomic_write_replaces_and_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "a" / "table.bin"
    store.atomic_write_bytes(target, b"first")
    store.atomic_write_bytes(target, b"second")
    assert target.read_bytes() == b"second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["table.bin"]
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_write_that_fails_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "results.json"
    store.atomic_write_text(target, "old")

    def broken_replace(source, destination):
        raise OSError(errno.ENOSPC, "No space left on device")

    import synergysim._atomic

    monkeypatch.setattr(synergysim._atomic.os, "replace", broken_replace)
    with pytest.raises(InputError) as caught:  # the path and the cause in words, for the one-line message
        store.atomic_write_text(target, "new")
    assert caught.value.source == str(target) and caught.value.reason == "cannot write: the disk is full"
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_tables_as_parquet_with_csv_copies_of_the_small_ones(tmp_path):
    small = pd.DataFrame({"recording": ["a", "b"], "trial": [1, 2], "activation": [0.5, 0.25]})
    store.write_table(tmp_path, "small", small)
    store.write_table(tmp_path, "large", pd.DataFrame({"x": range(100)}), csv_max_rows=10)
    pd.testing.assert_frame_equal(read_table(tmp_path, "small"), small)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "small.csv"), small)
    assert (tmp_path / "large.parquet").exists() and not (tmp_path / "large.csv").exists()


def test_unit_cache(tmp_path):
    cache = store.UnitCache(tmp_path / "cache", unit_version="5")
    assert cache.get("trial", "k1") is store.UnitCache.MISSING
    cache.put("trial", "k1", {"torque": 101.5}, unit="p1.csv#1")
    assert [p.name for p in (tmp_path / "cache" / "trial").iterdir()] == ["k1.npz"]
    assert cache.get("trial", "k1", unit="p1.csv#1") == {"torque": 101.5}
    assert cache.keys("trial") == {"k1"}
    assert cache.rejected == []  # a unit not done is missing, not rejected
    (tmp_path / "cache" / "trial" / "k2.npz").write_bytes(b"half an entr")  # damaged: redo, not crash
    assert cache.get("trial", "k2", unit="p1.csv#2") is store.UnitCache.MISSING
    assert cache.stats() == {"trial": {"cached": 1, "computed": 2}}
    [(kind, unit, reason)] = cache.rejected
    assert (kind, unit) == ("trial", "p1.csv#2") and reason == "k2.npz is not a cache entry (not an .npz file)"
    cache.clear()
    assert cache.get("trial", "k1") is store.UnitCache.MISSING


def test_file_hash(tmp_path):
    import hashlib

    path = tmp_path / "f.csv"
    path.write_bytes(b"x" * 3_000_000)
    assert store.file_sha256(path) == hashlib.sha256(b"x" * 3_000_000).hexdigest()


def test_outputs_are_fsynced_and_cache_entries_are_checked_instead(tmp_path, monkeypatch):
    """A table reaches the disk before it replaces the old one (fsync); a cache entry does not need
    to: one a power loss left empty or torn (what skipping the fsync risks) is rejected when read
    and its unit computed again."""
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    store.write_table(tmp_path, "torques", pd.DataFrame({"torque_nm": [1.0, 2.0]}))
    assert len(synced) == 2  # the Parquet file and its CSV copy
    cache = store.UnitCache(tmp_path / "cache", unit_version="6")
    cache.put("trial", "k1", {"rows": [{"torque_nm": 1.5, "muscle": "RF", "trial": 1}]}, unit="p1.csv#1")
    assert len(synced) == 2  # the entry: no fsync
    entry = tmp_path / "cache" / "trial" / "k1.npz"
    whole = entry.read_bytes()
    assert cache.get("trial", "k1", unit="p1.csv#1") == {"rows": [{"torque_nm": 1.5, "muscle": "RF", "trial": 1}]}
    for torn in (b"", whole[: len(whole) // 2], whole[:-1]):  # what a lost page cache can leave
        entry.write_bytes(torn)
        assert cache.get("trial", "k1", unit="p1.csv#1") is store.UnitCache.MISSING
    assert len(cache.rejected) == 3


def test_a_table_just_written_is_read_back_unparsed_while_the_file_holds_its_bytes(tmp_path, monkeypatch):
    """The run's report reads the tables the run just wrote from memory, but only while each file
    holds the very bytes written: bytes changed in place (same size, same file) are parsed again, a
    file replaced by other valid content is that content."""
    from synergysim.report import results

    table = pd.DataFrame({"recording": ["a", "b", "c"], "torque_nm": [1.5, -2.25, 3.0], "trial": [1, 2, 3]})
    store.write_table(tmp_path, "torques", table)
    parsed = []
    real = pd.read_parquet
    monkeypatch.setattr(pd, "read_parquet", lambda *a, **k: (parsed.append(1), real(*a, **k))[1])
    first = read_table(tmp_path, "torques")
    pd.testing.assert_frame_equal(first, table)
    first.loc[0, "torque_nm"] = 99.0  # a copy: the next read is not changed
    pd.testing.assert_frame_equal(read_table(tmp_path, "torques"), table)
    assert parsed == []
    path = tmp_path / "torques.parquet"
    data = path.read_bytes()
    statistics = data.index(struct.pack("<d", -2.25))  # the column's minimum, in its page header (no CRC)
    with open(path, "r+b") as stream:  # in place: the same file and size, other bytes
        stream.seek(statistics)
        stream.write(struct.pack("<d", -2.5))
    pd.testing.assert_frame_equal(read_table(tmp_path, "torques"), table)  # parsed: the values are intact
    assert parsed == [1]
    other = table.assign(torque_nm=[7.0, 8.0, 9.0])
    path.write_bytes(store.parquet_bytes(other))  # another writer's valid table
    pd.testing.assert_frame_equal(read_table(tmp_path, "torques"), other)
    store.write_table(tmp_path / "elsewhere", "torques", table)  # another folder's: this one's forgotten
    assert [p.parent for p in results._WRITTEN] == [tmp_path / "elsewhere"]


def test_tables_reach_the_disk_together_before_any_replaces_its_old_file(tmp_path, monkeypatch):
    """write_tables: every file (Parquet and CSV) fsync'ed before the first rename, each written
    once; a rename that fails leaves that table's old file and names it."""
    import synergysim._atomic as atomic

    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd)))
    monkeypatch.setattr(atomic.os, "replace", lambda a, b: (events.append(("replace", os.path.basename(b))), real_replace(a, b)))
    tables = {"torques": pd.DataFrame({"torque_nm": [1.0, 2.0]}), "trials": pd.DataFrame({"trial": [1, 2, 3]})}
    paths = store.write_tables(tmp_path, tables)
    assert [p.name for p in paths] == ["torques.parquet", "trials.parquet"]
    assert events[:4] == ["fsync"] * 4
    assert events[4:] == [("replace", n) for n in ("torques.parquet", "torques.csv", "trials.parquet", "trials.csv")]
    for name, table in tables.items():
        pd.testing.assert_frame_equal(read_table(tmp_path, name), table)
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / f"{name}.csv"), table)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["torques.csv", "torques.parquet", "trials.csv", "trials.parquet"]

    def full(source, destination):
        if str(destination).endswith("trials.parquet"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(source, destination)

    monkeypatch.setattr(atomic.os, "replace", full)
    with pytest.raises(InputError) as caught:
        store.write_tables(tmp_path, {"trials": pd.DataFrame({"trial": [7]})})
    assert caught.value.source == str(tmp_path / "trials.parquet") and "the disk is full" in caught.value.reason
    pd.testing.assert_frame_equal(read_table(tmp_path, "trials"), tables["trials"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["torques.csv", "torques.parquet", "trials.csv", "trials.parquet"]
