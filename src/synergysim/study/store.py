"""The results store: atomic writes, tidy tables (Parquet, CSV copies of the small ones), the unit cache.

The run folder is read back by :mod:`synergysim.report.results` (the report does not import the
study package).

Every file is written to a temporary file in the same folder and renamed over the target
(``os.replace``, see :mod:`synergysim._atomic`), so a run killed at any moment leaves either the
old file or the new one, never a half-written one. A write that fails (a full disk, a read-only or
unwritable place) is an :class:`~synergysim.errors.InputError` naming the file and the cause in
words (:func:`write_cause`), and leaves the old file (or none): the units cached before it stay, so
a later ``--resume`` carries on from them.

The unit cache keeps one entry per finished unit, ``OUT/cache/<kind>/<key>.npz``, named by the
unit's key (sha256 of the unit's id, its input bytes, the configuration sections it depends on and
the units' code version). An entry holds data, never code (no pickle): a JSON manifest and numpy
arrays in an uncompressed ``.npz`` read with ``allow_pickle=False``, tables as Parquet bytes
(:func:`entry_bytes`). It carries its own kind, unit, key and unit version, checked when it is
read (:func:`read_entry`): an entry that is damaged, another unit's (copied over this one's name)
or written by other units is not used; the unit is computed again and the run says so. Entries
are therefore written without the fsync the outputs get (``durable=False``): one a power loss left
torn is such a damaged entry, while a killed process leaves the old entry or the new one.

Where a unit runs (this process, or a worker of a local cluster), its result is cached and its
files written there (:class:`synergysim.study.executors.UnitSink`), and only what the run holds of
it comes back.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import io
import json
import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from synergysim import _atomic
from synergysim.errors import InputError
from synergysim.report.results import RUN_TABLES

#: Tables with at most this many rows also get a CSV copy beside the Parquet file.
CSV_MAX_ROWS = 50_000

#: The tables every study run writes (the report's list, which checks a run folder has them).
TABLES = RUN_TABLES


__all__ = ["atomic_write_bytes", "atomic_write_text", "atomic_write_json", "file_sha256", "text_sha256",
           "write_table", "write_tables", "parquet_bytes", "write_cause", "UnitCache", "CacheEntryError", "entry_bytes",
           "read_entry", "check_cacheable",
           "CACHED_TYPES", "TABLES", "CSV_MAX_ROWS"]

#: The cause of a failed write, in words, by errno (the wording of the CLI's ``--out`` tables).
WRITE_CAUSES = {errno.ENOSPC: "the disk is full", errno.EACCES: "permission denied",
                errno.EPERM: "permission denied", errno.EROFS: "the file system is read-only",
                errno.EDQUOT: "the disk quota is exceeded", errno.ENOTDIR: "a file is in the way of a folder",
                errno.EEXIST: "a file is in the way of a folder",
                errno.EISDIR: "a folder is in the way of the file"}


def write_cause(error: OSError) -> str:
    """Why a write failed, in words (:data:`WRITE_CAUSES`, else the system's message)."""
    return WRITE_CAUSES.get(error.errno, error.strerror or str(error))


def atomic_write_bytes(path, data: bytes, *, durable: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`synergysim._atomic.atomic_write_bytes`; not
    ``durable``: without the fsync, for a file checked when read); a failed write is an InputError
    naming the path and the cause, and leaves no partial file."""
    try:
        return _atomic.atomic_write_bytes(path, data, durable=durable)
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


def parquet_bytes(table: pd.DataFrame) -> bytes:
    """A table as Parquet bytes that can tell when they are damaged: each page with its CRC and the
    file's metadata with the sha256 of the content as read back
    (:func:`synergysim.report.results.table_digest`, under ``DIGEST_KEY``), which the report checks."""
    return _parquet_bytes(table)[0]


def _parquet_bytes(table: pd.DataFrame) -> tuple[bytes, pd.DataFrame]:
    """(:func:`parquet_bytes`, the table as pandas reads those bytes back)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from synergysim.report.results import DIGEST_KEY, table_digest

    arrow = pa.Table.from_pandas(table, preserve_index=False)  # what DataFrame.to_parquet(index=False) writes
    buffer = io.BytesIO()
    pq.write_table(arrow, buffer)
    back = pd.read_parquet(io.BytesIO(buffer.getvalue()))
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                           DIGEST_KEY: table_digest(back).encode("ascii")})
    buffer = io.BytesIO()
    pq.write_table(arrow, buffer, write_page_checksum=True)
    return buffer.getvalue(), back


def write_table(out, name: str, table: pd.DataFrame, *, csv_max_rows: int = CSV_MAX_ROWS) -> Path:
    """Write ``OUT/<name>.parquet`` (:func:`parquet_bytes`) and ``OUT/<name>.csv`` when small,
    atomically; the report of the run reads the table back from memory while the file holds these
    bytes (:func:`synergysim.report.results.remember_table`)."""
    return write_tables(out, {name: table}, csv_max_rows=csv_max_rows)[0]


def write_tables(out, tables: dict, *, csv_max_rows: int = CSV_MAX_ROWS) -> list[Path]:
    """:func:`write_table` of each ``name -> table`` of ``tables``, their files fsync'ed together
    (:func:`synergysim._atomic.atomic_write_many`: each replaces its old one after every file is on
    the disk); the Parquet files' paths, in order."""
    from synergysim.report.results import remember_table

    out = Path(out)
    files, kept, stale = [], [], []
    for name, table in tables.items():
        table = table.reset_index(drop=True)
        data, back = _parquet_bytes(table)
        files.append((out / f"{name}.parquet", data))
        kept.append((out / f"{name}.parquet", data, back))
        if len(table) <= csv_max_rows:
            files.append((out / f"{name}.csv", table.to_csv(index=False).encode("utf-8")))
        else:
            stale.append(out / f"{name}.csv")
    try:
        _atomic.atomic_write_many(files)
    except OSError as error:
        raise InputError(error.filename or out, f"cannot write: {write_cause(error)}") from None
    for path, data, back in kept:
        remember_table(path, data, back)
    for path in stale:
        path.unlink(missing_ok=True)
    return [path for path, _, _ in kept]


# ------------------------------------------------------------------------------ the unit cache
#
# A cache entry is data, never code: one uncompressed ``.npz`` file (a zip of ``.npy`` arrays,
# read with ``allow_pickle=False``) holding a JSON manifest and the entry's arrays, byte strings
# and tables (Parquet, stored as bytes). The manifest says what the entry is (its kind, unit, key
# and unit version, checked when it is read) and holds the unit's result as a tree of tagged JSON
# nodes for exactly the types the units return (:data:`CACHED_TYPES`); anything else is refused
# when the entry is written (a TypeError: a unit returning it is a programming error).

#: The file name ending of a cache entry.
ENTRY_SUFFIX = ".npz"
#: What a cache entry's manifest says it is (``format``, ``format_version``).
ENTRY_FORMAT, ENTRY_FORMAT_VERSION = "synergysim unit cache entry", 1
#: The types a unit's result may hold (what :func:`entry_bytes` stores), in words.
CACHED_TYPES = ("dict, list, tuple, str, int, float, bool, None, bytes, numpy arrays (bool, integer, float, complex, "
                "text) and numpy scalars (bool, integer, float), pandas DataFrames (text column names) and the "
                "dataclasses Trial, RecordingActivity and CutoffResult")
_ROWS = "synergysim rows"  # the column holding the rows of a table whose columns are all objects
_MEMBER = re.compile(r"(manifest|m[0-9]+)\.npy")
_PLAIN = (type(None), bool, int, str, float)  # the types that are JSON nodes of their own


def _cached_dataclasses() -> dict[str, type]:
    """The dataclasses a unit's result may hold, by the name an entry gives them. Only these are
    ever built from an entry: a name is looked up here, never imported from what the file says."""
    from synergysim.emg.activations import RecordingActivity
    from synergysim.emg.spectrum import CutoffResult
    from synergysim.emg.trials import Trial

    return {"Trial": Trial, "RecordingActivity": RecordingActivity, "CutoffResult": CutoffResult}


class CacheEntryError(ValueError):
    """A cache entry that cannot be used: damaged, not a cache entry, or another unit's."""


class _Encoder:
    """A unit's result as a tree of JSON nodes and the arrays it refers to (``members``).

    Nodes: JSON's own ``null``, booleans, numbers, strings and lists (a Python list); every other
    type is an object with a tag ``"$"``: ``dict`` (``map``: text keys, or ``items``: [key, value]
    pairs), ``tuple``, ``bytes``, ``ndarray``, ``DataFrame`` (members), ``scalar`` (a numpy scalar:
    ``dtype`` and ``value``) and ``dataclass`` (``class`` and ``fields``).
    """

    def __init__(self, *, store: bool = True):
        self.members: dict[str, np.ndarray] = {}
        self.shared: dict[int, str] = {}  # id of a byte string -> its member
        self.store = store  # False: only check the types (a run without an output folder)
        self.dataclasses = {cls: name for name, cls in _cached_dataclasses().items()}

    def member(self, array: np.ndarray) -> str:
        name = f"m{len(self.members)}"
        self.members[name] = array if self.store else np.empty(0)
        return name

    def encode(self, value, where: str):
        kind = type(value)
        if kind in _PLAIN:
            return value
        if kind is list:
            if all(type(item) in _PLAIN for item in value):  # a list of plain values is its own node
                return list(value)
            return [self.encode(item, f"{where}[{i}]") for i, item in enumerate(value)]
        if kind is tuple:
            return {"$": "tuple", "items": [self.encode(item, f"{where}[{i}]") for i, item in enumerate(value)]}
        if kind is dict:
            if all(type(k) is str for k in value):
                if all(type(v) in _PLAIN for v in value.values()):  # a table row: its values are their own nodes
                    return {"$": "dict", "map": dict(value)}
                return {"$": "dict", "map": {k: self.encode(v, f"{where}[{k!r}]") for k, v in value.items()}}
            return {"$": "dict", "items": [[self.encode(k, f"{where} key {k!r}"), self.encode(v, f"{where}[{k!r}]")]
                                           for k, v in value.items()]}
        if kind is bytes:  # one member for a byte string the result holds twice (a figure's PNG)
            if id(value) not in self.shared:
                self.shared[id(value)] = self.member(np.frombuffer(value, dtype=np.uint8))
            return {"$": "bytes", "member": self.shared[id(value)]}
        if kind is np.ndarray:
            if value.dtype.kind not in "biufcU" or value.dtype.fields is not None:
                raise self.refused(value, where, f"an array of dtype {value.dtype}")
            return {"$": "ndarray", "member": self.member(value)}
        if isinstance(value, np.generic) and value.dtype.kind in "biuf":
            return {"$": "scalar", "dtype": value.dtype.name, "value": value.item()}
        if kind is pd.DataFrame:
            return self.frame(value, where)
        if kind in self.dataclasses:
            return self.dataclass(value, where)
        raise self.refused(value, where)

    def frame(self, frame: pd.DataFrame, where: str) -> dict:
        """A DataFrame: its columns of object dtype as JSON lists (each value a node, so a ``None``
        stays ``None``), the others and the index as Parquet bytes."""
        columns = list(frame.columns)
        if frame.columns.nlevels != 1 or not all(type(c) is str for c in columns) or len(set(columns)) != len(columns):
            raise self.refused(frame, where, "a DataFrame without distinct text column names")
        objects = []  # [column, its values as nodes]; an object column of other values is left to Parquet
        for column in columns:
            if frame[column].dtype == object:
                members, shared = dict(self.members), dict(self.shared)
                try:
                    objects.append([column, [self.encode(v, where) for v in frame[column].tolist()]])
                except TypeError:  # e.g. pd.NA: the column goes to Parquet, without what its values added
                    self.members, self.shared = members, shared
        node = {"$": "DataFrame", "columns": columns, "objects": objects}
        rest = frame.drop(columns=[column for column, _ in objects])
        if not len(rest.columns):  # Parquet keeps no rows without a column: one to hold them
            rest = pd.DataFrame({_ROWS: np.zeros(len(frame), dtype=np.int8)}, index=frame.index)
            rest.attrs = dict(frame.attrs)
            node["rows_column"] = True
        if not self.store:
            node["member"] = self.member(np.empty(0))
            return node
        buffer = io.BytesIO()
        try:
            rest.to_parquet(buffer, index=None)
        except (ValueError, TypeError, NotImplementedError) as error:  # pyarrow's errors derive from these
            what = f"a DataFrame Parquet cannot hold ({type(error).__name__}: {error})"
            raise self.refused(frame, where, what) from None
        node["member"] = self.member(np.frombuffer(buffer.getvalue(), dtype=np.uint8))
        return node

    def dataclass(self, value, where: str) -> dict:
        fields = dataclasses.fields(value)
        extra = set(getattr(value, "__dict__", {})) - {f.name for f in fields}
        if extra or not all(f.init for f in fields):
            raise self.refused(value, where, f"a {type(value).__name__} with attributes its constructor does not take "
                                             f"({', '.join(sorted(extra)) or 'init=False fields'})")
        return {"$": "dataclass", "class": self.dataclasses[type(value)],
                "fields": {f.name: self.encode(getattr(value, f.name), f"{where}.{f.name}") for f in fields}}

    @staticmethod
    def refused(value, where: str, what: str | None = None) -> TypeError:
        what = what or f"a {type(value).__module__}.{type(value).__qualname__}"
        return TypeError(f"the unit cache cannot store {what} (at {where}); a unit's result holds only {CACHED_TYPES}")


class _Decoder:
    """A unit's result back from its tree (:class:`_Encoder`) and the entry's members; anything
    not in that shape is a :class:`CacheEntryError`."""

    def __init__(self, members):
        self.members = members
        self.used: set[str] = set()
        self.byte_strings: dict[str, bytes] = {}
        self.dataclasses = _cached_dataclasses()

    def array(self, name) -> np.ndarray:
        if not isinstance(name, str) or name == "manifest" or name in self.used:
            raise CacheEntryError(f"member {name!r} is not one of its arrays or is used twice")
        self.used.add(name)
        return self.members[name]

    def byte_string(self, name) -> bytes:
        return _byte_string(self.array(name), name)

    def decode(self, node):
        if node is None or type(node) in (bool, int, float, str):
            return node
        if type(node) is list:
            return [self.decode(item) for item in node]
        if type(node) is not dict:
            raise CacheEntryError(f"a node of type {type(node).__name__}")
        tag = node.get("$")
        if tag == "dict" and "map" in node:
            return {str(k): self.decode(v) for k, v in dict(node["map"]).items()}
        if tag == "dict":
            return {self.decode(k): self.decode(v) for k, v in node["items"]}
        if tag == "tuple":
            return tuple(self.decode(item) for item in node["items"])
        if tag == "bytes":  # a byte string may be held twice
            name = node["member"]
            if name not in self.byte_strings:
                self.byte_strings[name] = self.byte_string(name)
            return self.byte_strings[name]
        if tag == "ndarray":
            return self.array(node["member"])
        if tag == "scalar":
            dtype = np.dtype(str(node["dtype"]))
            if dtype.kind not in "biuf":
                raise CacheEntryError(f"a scalar of dtype {dtype}")
            return dtype.type(node["value"])
        if tag == "DataFrame":
            return self.frame(node)
        if tag == "dataclass":
            cls = self.dataclasses.get(node["class"])
            if cls is None:
                raise CacheEntryError(f"an object of class {node['class']!r}")
            fields = dict(node["fields"])
            if set(fields) != {f.name for f in dataclasses.fields(cls)}:
                raise CacheEntryError(f"a {node['class']} with other fields than its class")
            return cls(**{name: self.decode(value) for name, value in fields.items()})
        raise CacheEntryError(f"a node tagged {tag!r}")

    def frame(self, node) -> pd.DataFrame:
        frame = pd.read_parquet(io.BytesIO(self.byte_string(node["member"])))
        if node.get("rows_column") is True:
            frame = frame.drop(columns=[_ROWS])
        for column, values in node["objects"]:
            values = [self.decode(v) for v in values]
            if len(values) != len(frame):
                raise CacheEntryError(f"column {column!r} has {len(values)} values for {len(frame)} rows")
            frame[str(column)] = pd.Series(values, index=frame.index, dtype=object)
        columns = [str(c) for c in node["columns"]]
        if sorted(columns) != sorted(map(str, frame.columns)):
            raise CacheEntryError("a table whose columns are not the ones it lists")
        return frame[columns]


def _npy_array(data: bytes, name: str) -> np.ndarray:
    """One ``.npy`` member as an array, read without pickle, once its header says what the bytes
    hold: a plain dtype (no objects) and a shape whose size is the member's data (so a forged
    header cannot ask for more memory than the file holds)."""
    stream = io.BytesIO(data)
    version = np.lib.format.read_magic(stream)
    if version not in ((1, 0), (2, 0)):
        raise CacheEntryError(f"member {name} is an .npy file of version {version}")
    header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, _, dtype = header(stream)
    if dtype.hasobject:
        raise CacheEntryError(f"member {name} is an array of objects (which would need pickle)")
    if math.prod(shape) * dtype.itemsize != len(data) - stream.tell():
        raise CacheEntryError(f"member {name} does not hold the {shape} array its header gives")
    return np.lib.format.read_array(io.BytesIO(data), allow_pickle=False)


def _byte_string(array: np.ndarray, name: str) -> bytes:
    if array.dtype != np.uint8 or array.ndim != 1:
        raise CacheEntryError(f"member {name} is not a byte string")
    return array.tobytes()


def check_cacheable(value, *, where: str = "the unit's result") -> None:
    """Raise TypeError when ``value`` holds a type the unit cache does not store (:data:`CACHED_TYPES`)."""
    _Encoder(store=False).encode(value, where)


def entry_bytes(value, *, kind: str, key: str, unit: str | None, unit_version: str) -> bytes:
    """A cache entry: an uncompressed ``.npz`` of the JSON manifest (what the entry is and the
    result's tree) and the result's arrays, byte strings and tables.

    Raises TypeError when ``value`` holds a type not in :data:`CACHED_TYPES`.
    """
    encoder = _Encoder()
    tree = encoder.encode(value, "the unit's result")
    manifest = {"format": ENTRY_FORMAT, "format_version": ENTRY_FORMAT_VERSION, "kind": kind, "key": key,
                "unit": unit, "unit_version": str(unit_version), "value": tree}
    text = json.dumps(manifest, allow_nan=True, separators=(",", ":"))
    buffer = io.BytesIO()
    np.savez(buffer, manifest=np.frombuffer(text.encode("utf-8"), dtype=np.uint8), **encoder.members)
    return buffer.getvalue()


def _entry_errors() -> tuple[type[BaseException], ...]:
    """What reading a damaged or forged entry can raise: the zip, npy, JSON and Parquet parsers'
    errors (pyarrow's derive from ValueError, TypeError, OSError, ... or ArrowException), a
    manifest of the wrong shape (KeyError, TypeError, ...), one nested too deep (RecursionError)."""
    import pyarrow

    return (CacheEntryError, zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, TypeError, KeyError, IndexError,
            AttributeError, OSError, EOFError, RuntimeError, OverflowError, pyarrow.ArrowException)


def read_entry(data: bytes, *, kind: str, key: str, unit: str | None, unit_version: str):
    """The unit result an entry (:func:`entry_bytes`) holds, when it is the entry of unit ``unit``
    (None: any unit) of ``kind`` with ``key``, written by units of ``unit_version``.

    Raises :class:`CacheEntryError` with the reason otherwise (not a cache entry, damaged, another
    unit's, older units'). Nothing in an entry runs code: its arrays are read with
    ``allow_pickle=False``, its tables by pyarrow, its tree only builds the types of
    :data:`CACHED_TYPES`; each member's CRC-32 is checked, so a flipped byte is a damaged entry.
    """
    try:
        return _read_entry(data, kind=kind, key=key, unit=unit, unit_version=unit_version)
    except CacheEntryError:
        raise
    except _entry_errors() as error:
        raise CacheEntryError(f"damaged ({type(error).__name__}: {str(error)[:200]})") from None


def _read_entry(data: bytes, *, kind, key, unit, unit_version):
    if not zipfile.is_zipfile(io.BytesIO(data)):
        raise CacheEntryError("not a cache entry (not an .npz file)")
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        infos = archive.infolist()
        names = [info.filename for info in infos]
        if (len(set(names)) != len(names) or not all(_MEMBER.fullmatch(name) for name in names)
                or "manifest.npy" not in names):
            raise CacheEntryError("not a cache entry (its members are not a manifest and arrays)")
        if any(info.compress_type != zipfile.ZIP_STORED or info.file_size != info.compress_size for info in infos):
            raise CacheEntryError("not a cache entry (its members are compressed)")  # so none inflates past the file
        # each member read whole (zipfile checks its CRC-32: a flipped byte is a damaged entry), then
        # parsed as one .npy array without pickle (what np.load does, with the CRC certain)
        members = {info.filename[:-len(".npy")]: _npy_array(archive.read(info), info.filename) for info in infos}
    manifest = json.loads(_byte_string(members["manifest"], "manifest").decode("utf-8"))
    if not isinstance(manifest, dict) or manifest.get("format") != ENTRY_FORMAT:
        raise CacheEntryError("not a cache entry (no manifest)")
    if manifest.get("format_version") != ENTRY_FORMAT_VERSION:
        raise CacheEntryError(f"an entry of format version {manifest.get('format_version')!r}, "
                              f"this version reads {ENTRY_FORMAT_VERSION}")
    if (manifest.get("kind") != kind or manifest.get("key") != key
            or (unit is not None and manifest.get("unit") != unit)):
        raise CacheEntryError(f"the entry of another unit ({manifest.get('kind')} {manifest.get('unit')}, "
                              f"key {str(manifest.get('key'))[:12]}...)")
    if manifest.get("unit_version") != str(unit_version):
        raise CacheEntryError(f"written by units of version {manifest.get('unit_version')!r}, "
                              f"these are {unit_version!r}")
    decoder = _Decoder(members)
    value = decoder.decode(manifest["value"])
    if decoder.used | {"manifest"} != set(members):
        raise CacheEntryError("members that its manifest does not use")
    return value


class UnitCache:
    """Finished units of work, one entry per unit: ``<root>/<kind>/<key>.npz`` (:func:`entry_bytes`).

    ``get`` returns :data:`MISSING` for a unit not done, or whose entry cannot be used (damaged,
    another unit's, written by other units: :func:`read_entry`); such an entry is listed in
    ``rejected`` (``(kind, unit, reason)``), for the run to say so, and the unit is computed again.
    ``put`` writes atomically, so a unit is either cached whole or not at all. ``hits`` and
    ``misses`` count per kind, for the log and provenance. ``unit_version`` is the units' code
    version the entries carry (:data:`synergysim.study.stages.UNIT_VERSION` by default).
    """

    MISSING = object()

    def __init__(self, root, *, unit_version: str | None = None):
        if unit_version is None:
            from synergysim.study.stages import UNIT_VERSION as unit_version
        self.root = Path(root)
        self.unit_version = str(unit_version)
        self.hits: dict[str, int] = {}
        self.misses: dict[str, int] = {}
        self.rejected: list[tuple[str, str | None, str]] = []

    def _path(self, kind: str, key: str) -> Path:
        return self.root / kind / f"{key}{ENTRY_SUFFIX}"

    def get(self, kind: str, key: str, *, unit: str | None = None):
        """The cached result of unit ``unit`` (None: not checked) of ``kind`` with ``key``, or :data:`MISSING`."""
        path = self._path(kind, key)
        try:
            data = path.read_bytes()
            value = read_entry(data, kind=kind, key=key, unit=unit, unit_version=self.unit_version)
        except FileNotFoundError:
            value = self.MISSING
        except OSError as error:
            value = self._reject(kind, unit, f"{path.name} cannot be read ({error.strerror or error})")
        except CacheEntryError as error:
            value = self._reject(kind, unit, f"{path.name} is {error}")
        counter = self.misses if value is self.MISSING else self.hits
        counter[kind] = counter.get(kind, 0) + 1
        return value

    def _reject(self, kind, unit, reason):
        self.rejected.append((kind, unit, reason))
        return self.MISSING

    def peek(self, kind: str, key: str, *, unit: str | None = None):
        """The cached value (or :data:`MISSING`) without counting a hit or a miss (a unit read
        back later in the run)."""
        hits, misses = dict(self.hits), dict(self.misses)
        value = self.get(kind, key, unit=unit)
        self.hits, self.misses = hits, misses
        return value

    def put(self, kind: str, key: str, value, *, unit: str | None = None) -> None:
        """Cache ``value`` as the result of unit ``unit`` of ``kind`` with ``key`` (TypeError for a
        value holding a type not in :data:`CACHED_TYPES`; InputError when it cannot be written)."""
        data = entry_bytes(value, kind=kind, key=key, unit=unit, unit_version=self.unit_version)
        # atomic, without the fsync: an entry a power loss left empty or torn fails its CRC when
        # read, and the unit is computed again (a killed process leaves the old entry or the new one)
        atomic_write_bytes(self._path(kind, key), data, durable=False)

    def keys(self, kind: str) -> set[str]:
        folder = self.root / kind
        return {p.name[:-len(ENTRY_SUFFIX)] for p in folder.glob(f"*{ENTRY_SUFFIX}")} if folder.exists() else set()

    def clear(self) -> None:
        import shutil

        if self.root.exists():
            shutil.rmtree(self.root)

    def stats(self) -> dict:
        kinds = sorted(set(self.hits) | set(self.misses))
        return {kind: {"cached": self.hits.get(kind, 0), "computed": self.misses.get(kind, 0)} for kind in kinds}
