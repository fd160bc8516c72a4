"""A run folder's stored results as the report reads them: the tables (Parquet) and the JSON
documents (``provenance.json``, ``extras.json``, ``leg_geometry.json``).

:mod:`synergysim.study` writes them; the report (and any analysis of an old run) reads them here,
without the study package, OpenSim or the recordings.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import pandas as pd

from synergysim.errors import InputError

__all__ = ["check_run_folder", "read_document", "read_table", "read_tables", "remember_table", "table_digest",
           "RUN_TABLES", "DIGEST_KEY"]

#: The tables every finished run writes (the calibration and closed-loop tables only when it ran them).
RUN_TABLES = ("recordings", "trials", "activations", "torques", "torque_muscles", "evolved", "comparison",
              "correlations", "synergies", "synergy_vaf", "submaximal", "clipping", "failures")
#: The key of a table's Parquet metadata holding the sha256 of its content (:func:`table_digest`).
DIGEST_KEY = b"synergysim.content_sha256"


def table_digest(frame: pd.DataFrame) -> str:
    """sha256 (hex) of a table's content as read back: its column names and dtypes, index and
    values (:func:`pandas.util.hash_pandas_object`), what a damaged file cannot keep."""
    digest = hashlib.sha256()
    digest.update(json.dumps([[str(c), str(t)] for c, t in frame.dtypes.items()]).encode())
    digest.update(str(frame.index.dtype).encode())
    digest.update(pd.util.hash_pandas_object(frame, index=True).to_numpy().tobytes())
    return digest.hexdigest()


def _parquet_errors() -> tuple[type[BaseException], ...]:
    """What pyarrow and pandas raise on a damaged Parquet file: pyarrow's errors (they derive from
    OSError, ValueError, ... or ArrowException), a damaged pandas metadata document (ValueError,
    KeyError, TypeError, IndexError)."""
    import pyarrow

    return (OSError, ValueError, TypeError, KeyError, IndexError, NotImplementedError, pyarrow.ArrowException)


#: The tables this process last wrote into one run folder: path -> (the file's bytes, the table as
#: read back from them), so that the run's report parses none of them again (:func:`read_table`:
#: a file still holding exactly those bytes is that table). One folder's at a time.
_WRITTEN: dict[Path, tuple[bytes, pd.DataFrame]] = {}


def remember_table(path, data: bytes, frame: pd.DataFrame) -> None:
    """Note that ``path`` was just written with ``data``, which read back as ``frame``
    (:func:`synergysim.study.store.write_table`); the tables of another folder are forgotten."""
    path = Path(path).absolute()
    if any(other.parent != path.parent for other in _WRITTEN):
        _WRITTEN.clear()
    _WRITTEN[path] = (data, frame)


def read_table(out, name: str) -> pd.DataFrame:
    """The table ``OUT/<name>.parquet`` of a run.

    :class:`~synergysim.errors.InputError` naming the file when it is missing or damaged: not a
    Parquet file, truncated, a page whose checksum fails, or a content that is not the one written
    (the sha256 the run stored in the file's metadata, :data:`DIGEST_KEY`; a table written before
    it had one is read as it is). A file holding the very bytes this process wrote there last
    (:func:`remember_table`) is not parsed again: the table read back from them when they were
    written, a copy.
    """
    import pyarrow.parquet as pq

    path = Path(out) / f"{name}.parquet"
    if not path.is_file():
        raise InputError(path, "no such table (the run folder lacks it: run the study again into it)")
    try:
        data = path.read_bytes()
        written = _WRITTEN.get(path.absolute())
        if written is not None and written[0] == data:
            return written[1].copy()
        # one thread: a page failing its checksum while pyarrow's other threads still decode the
        # file's other columns left them running when the CLI exits (std::terminate, exit -6)
        frame = pd.read_parquet(io.BytesIO(data), page_checksum_verification=True, use_threads=False)
        stored = (pq.read_schema(io.BytesIO(data)).metadata or {}).get(DIGEST_KEY)
    except _parquet_errors() as error:
        raise InputError(path, f"damaged: not a readable Parquet table ({type(error).__name__}: "
                               f"{str(error).splitlines()[0][:200] if str(error) else 'no detail'})") from None
    if stored is not None and stored.decode("ascii", "replace") != table_digest(frame):
        raise InputError(path, "damaged: its content is not the one the run wrote (the checksum in its metadata "
                               "differs)")
    return frame


def read_tables(out) -> dict[str, pd.DataFrame]:
    """Every table of a run folder (each ``OUT/<name>.parquet``), by name (:func:`read_table`),
    with the joint's angle column (``ankle_angle_deg``, ... : the joint of the run's provenance)
    under the name the report reads (:func:`synergysim.task.table_from_joint`)."""
    from synergysim.task import table_from_joint

    joint = (read_document(out, "provenance").get("model") or {}).get("joint") or "knee"
    return {path.stem: table_from_joint(read_table(out, path.stem), joint)
            for path in sorted(Path(out).glob("*.parquet"))}


def read_document(out, name: str) -> dict:
    """The JSON document ``OUT/<name>.json`` of a run; ``{}`` when the run wrote none, an
    InputError naming the file when it is not a JSON object."""
    path = Path(out) / f"{name}.json"
    if not path.exists():
        return {}
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise InputError(path, f"damaged: cannot be read as JSON ({error})") from None
    if not isinstance(document, dict):
        raise InputError(path, "damaged: not a JSON object")
    return document


#: What every run folder holds (:func:`synergysim.study.run_study` writes them before the report).
RUN_FILES = ("provenance.json", "recordings.parquet", "failures.parquet")


def check_run_folder(out) -> Path:
    """``out`` as the folder of a finished run, or :class:`~synergysim.errors.InputError` naming it
    and what it lacks (a missing folder, a file, a folder without a run's ``provenance.json``), or
    naming the table of :data:`RUN_TABLES` it lacks."""
    out = Path(out)
    if not out.exists():
        raise InputError(out, "the run folder does not exist")
    if not out.is_dir():
        raise InputError(out, "not a run folder (a file; give the OUT folder of `synergysim run`)")
    missing = [name for name in RUN_FILES if not (out / name).is_file()]
    if "provenance.json" in missing:  # not a run folder at all (else: the one table it lacks, below)
        raise InputError(out, f"not the folder of a finished run (no {', '.join(missing)}; give the OUT folder of "
                              "`synergysim run`)")
    try:
        document = json.loads((out / "provenance.json").read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise InputError(out / "provenance.json", f"cannot be read as JSON: {error}") from None
    if not isinstance(document, dict):
        raise InputError(out / "provenance.json", "is not a run's provenance (not a JSON object)")
    for name in RUN_TABLES:  # each table there (a damaged one is found when the report reads it)
        if not (out / f"{name}.parquet").is_file():
            raise InputError(out / f"{name}.parquet", "no such table (every finished run writes it: run the study "
                                                      "again into this folder)")
    return out
