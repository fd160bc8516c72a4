"""The results store: atomic writes, tidy tables (Parquet, CSV copies of the small ones), the unit cache.

The run folder is read back by :mod:`synergysim.report.results` (the report does not import the
study package).

Every file is written to a temporary file in the same folder and renamed over the target
(``os.replace``, see :mod:`synergysim._atomic`), so a run killed at any moment leaves either the
old file or the new one, never a half-written one. A write that fails (a full disk, a read-only or
unwritable place) is an :class:`~synergysim.errors.InputError` naming the file and the cause in
words (:func:`write_cause`), and leaves the old file (or none): the units cached before it stay, so
a later ``--resume`` carries on from them. The unit cache keeps one pickle per finished unit under ``OUT/cache/<kind>/``,
named by the unit's key (hash of its input bytes and of the configuration sections it depends on).
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import pickle
from pathlib import Path

import pandas as pd

from synergysim import _atomic
from synergysim.errors import InputError

#: Tables with at most this many rows also get a CSV copy beside the Parquet file.
CSV_MAX_ROWS = 50_000

#: The tables of a study run.
TABLES = ("recordings", "trials", "activations", "torques", "torque_muscles", "evolved", "comparison",
          "correlations", "synergies", "synergy_vaf", "submaximal", "failures")


__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "file_sha256", "text_sha256",
           "write_table", "write_cause", "UnitCache", "TABLES", "CSV_MAX_ROWS"]

#: The cause of a failed write, in words, by errno (the wording of the CLI's ``--out`` tables).
WRITE_CAUSES = {errno.ENOSPC: "the disk is full", errno.EACCES: "permission denied",
                errno.EPERM: "permission denied", errno.EROFS: "the file system is read-only",
                errno.EDQUOT: "the disk quota is exceeded", errno.ENOTDIR: "a file is in the way of a folder",
                errno.EEXIST: "a file is in the way of a folder",
                errno.EISDIR: "a folder is in the way of the file"}


def write_cause(error: OSError) -> str:
    """Why a write failed, in words (:data:`WRITE_CAUSES`, else the system's message)."""
    return WRITE_CAUSES.get(error.errno, error.strerror or str(error))


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`synergysim._atomic.atomic_write_bytes`); a
    failed write is an InputError naming the path and the cause, and leaves no partial file."""
    try:
        return _atomic.atomic_write_bytes(path, data)
    except OSError as error:
        raise InputError(path, f"cannot write: {write_cause(error)}") from None


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, as :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, document) -> Path:
    """Write ``document`` as indented JSON (NaN allowed), atomically."""
    return atomic_write_text(path, json.dumps(document, indent=2, sort_keys=False, default=str, allow_nan=True) + "\n")


def file_sha256(path, *, chunk_bytes: int = 1 << 20) -> str:
    """sha256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(chunk_bytes):
            digest.update(block)
    return digest.hexdigest()


def text_sha256(*parts: str) -> str:
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()


def write_table(out, name: str, table: pd.DataFrame, *, csv_max_rows: int = CSV_MAX_ROWS) -> Path:
    """Write ``OUT/<name>.parquet`` (and ``OUT/<name>.csv`` when small), atomically."""
    out = Path(out)
    table = table.reset_index(drop=True)
    buffer = io.BytesIO()
    table.to_parquet(buffer, index=False)
    path = atomic_write_bytes(out / f"{name}.parquet", buffer.getvalue())
    csv_path = out / f"{name}.csv"
    if len(table) <= csv_max_rows:
        atomic_write_text(csv_path, table.to_csv(index=False))
    elif csv_path.exists():
        csv_path.unlink()
    return path


class UnitCache:
    """Finished units of work, one pickle per unit: ``<root>/<kind>/<key>.pkl``.

    ``get`` returns :data:`MISSING` for a unit not done (or whose file is unreadable); ``put``
    writes atomically, so a unit is either cached whole or not at all. ``hits`` and ``misses``
    count per kind, for the log and provenance.
    """

    MISSING = object()

    def __init__(self, root):
        self.root = Path(root)
        self.hits: dict[str, int] = {}
        self.misses: dict[str, int] = {}

    def _path(self, kind: str, key: str) -> Path:
        return self.root / kind / f"{key}.pkl"

    def get(self, kind: str, key: str):
        path = self._path(kind, key)
        try:
            with open(path, "rb") as stream:
                value = pickle.load(stream)
        except FileNotFoundError:
            self.misses[kind] = self.misses.get(kind, 0) + 1
            return self.MISSING
        except Exception:  # a damaged cache file is a unit to redo, not an error
            self.misses[kind] = self.misses.get(kind, 0) + 1
            return self.MISSING
        self.hits[kind] = self.hits.get(kind, 0) + 1
        return value

    def peek(self, kind: str, key: str):
        """The cached value (or :data:`MISSING`) without counting a hit or a miss (a unit read
        back later in the run)."""
        hits, misses = dict(self.hits), dict(self.misses)
        value = self.get(kind, key)
        self.hits, self.misses = hits, misses
        return value

    def put(self, kind: str, key: str, value) -> None:
        atomic_write_bytes(self._path(kind, key), pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))

    def keys(self, kind: str) -> set[str]:
        folder = self.root / kind
        return {p.stem for p in folder.glob("*.pkl")} if folder.exists() else set()

    def clear(self) -> None:
        import shutil

        if self.root.exists():
            shutil.rmtree(self.root)

    def stats(self) -> dict:
        kinds = sorted(set(self.hits) | set(self.misses))
        return {kind: {"cached": self.hits.get(kind, 0), "computed": self.misses.get(kind, 0)} for kind in kinds}
