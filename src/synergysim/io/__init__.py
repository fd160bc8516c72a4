"""Readers of EMG files; every one returns a :class:`~synergysim.recording.Recording`.

``read(path)`` picks the reader from the file's content (magic bytes, header line) and then its
extension; ``read_study(folder)`` reads a study in the Leeds layout. One module per format:

=============  ==================  =====================================================
format         module              what
=============  ==================  =====================================================
``leeds-csv``  ``leeds_csv``       Leeds study CSV (``"Times","RF",...``, volts)
``uci``        ``uci``             UCI "EMG dataset in Lower Limb" text files
``spike2``     ``spike2``          CED Spike2 ``.smr`` (via neo)
``c3d``        ``c3d``             C3D analog channels (via ezc3d)
``edf``        ``edf``             EDF/EDF+/BDF (via pyedflib)
``csv``        ``generic_csv``     any CSV/TSV with a mapping and a rate or time column
``xlsx``       ``excel``           one sheet of an Excel workbook (via openpyxl)
=============  ==================  =====================================================

The format libraries (neo, ezc3d, pyedflib, openpyxl) are imported only when their reader runs;
the native ones (ezc3d, pyedflib, neo) parse in a child process with memory and time limits
(:mod:`synergysim.io._isolate`), so a corrupt file is an InputError, never a crash.

Subjects: a recording whose subject neither its file name nor its header gives is its own subject
(:func:`own_subject`, the path without its extension), with a warning in ``metadata['warnings']``,
unless ``subject=`` groups it with others.
"""

from __future__ import annotations

import importlib
import inspect

from synergysim.errors import InputError
from synergysim.io._common import check_file
from synergysim.io.study import read_study

#: format -> (module, reader function)
READERS: dict[str, tuple[str, str]] = {
    "leeds-csv": ("synergysim.io.leeds_csv", "read_leeds_csv"),
    "uci": ("synergysim.io.uci", "read_uci"),
    "spike2": ("synergysim.io.spike2", "read_spike2"),
    "c3d": ("synergysim.io.c3d", "read_c3d"),
    "edf": ("synergysim.io.edf", "read_edf"),
    "csv": ("synergysim.io.generic_csv", "read_generic_csv"),
    "xlsx": ("synergysim.io.excel", "read_excel"),
}
FORMAT_ALIASES = {"leeds": "leeds-csv", "smr": "spike2", "bdf": "edf", "tsv": "csv", "generic": "csv",
                  "generic-csv": "csv", "txt": "csv", "excel": "xlsx", "xlsm": "xlsx"}
_EXTENSIONS = {".smr": "spike2", ".c3d": "c3d", ".edf": "edf", ".bdf": "edf", ".csv": "csv", ".tsv": "csv",
               ".txt": "csv", ".xlsx": "xlsx", ".xlsm": "xlsx"}
#: File extensions :func:`read_study` looks at.
RECORDING_EXTENSIONS = tuple(_EXTENSIONS)


def reader_for(fmt: str):
    """The reader function of a format name (see :data:`READERS`)."""
    name = FORMAT_ALIASES.get(str(fmt).lower(), str(fmt).lower())
    if name not in READERS:
        allowed = ", ".join(repr(f) for f in READERS)
        raise InputError("fmt", f"allowed formats are {allowed}, but got {fmt!r} instead")
    module, function = READERS[name]
    return getattr(importlib.import_module(module), function)


def detect_format(path) -> str:
    """The format of a file, from its first bytes (and its extension when the content is plain text)."""
    from synergysim.io import c3d, edf, excel, leeds_csv, spike2, uci

    path = check_file(path)
    with open(path, "rb") as handle:
        head = handle.read(4096)
    if spike2.looks_like(head):
        return "spike2"
    if edf.looks_like(head):
        return "edf"
    if excel.looks_like(head, path):
        return "xlsx"
    if path.suffix.lower() in excel.EXTENSIONS:
        raise InputError(path, "not an Excel workbook (an .xlsx file is a zip archive; this one is not)")
    if path.suffix.lower() == ".xls":
        raise InputError(path, "an Excel 97-2003 workbook (.xls) is not read; save it as .xlsx")
    if path.suffix.lower() == ".c3d" or (c3d.looks_like(head) and b"\0" in head):
        return "c3d"
    text = head.decode("utf-8-sig", errors="replace")
    first = next((line for line in text.splitlines() if line.strip()), "")
    if uci.looks_like(first):
        return "uci"
    if leeds_csv.looks_like(first) and "\t" not in first and ";" not in first:
        return "leeds-csv"
    if b"\0" in head:
        raise InputError(path, "binary file of unknown format (not Spike2, C3D, EDF or BDF)")
    return _EXTENSIONS.get(path.suffix.lower(), "csv")


def own_subject(path, sheet=None) -> str:
    """The subject of a recording that names none: its own (the path without its extension, and
    the sheet of a workbook)."""
    from pathlib import Path

    own = Path(path).with_suffix("").as_posix()
    return f"{own}[{sheet}]" if sheet is not None else own


def with_subject(recording, subject):
    """The recording with ``subject`` given by the user, or its own when it has none (with a warning)."""
    from dataclasses import replace

    from synergysim.io._common import add_warning

    if subject is not None:
        text = str(subject).strip()
        if not text:
            raise InputError("subject", "expected a subject name, got an empty one")
        return replace(recording, subject=text)
    if recording.subject is not None:
        return recording
    own = own_subject(recording.source, recording.metadata.get("sheet"))
    metadata = dict(recording.metadata)
    add_warning(metadata, f"no subject in the file name or header: the recording is its own subject {own!r} "
                          "(normalised on its own; group recordings with subject= / --subject)")
    return replace(recording, subject=own, metadata=metadata)


def read(path, *, mapping=None, rate_hz=None, fmt=None, unit=None, subject=None, **options):
    """Read one recording file of any supported format.

    Parameters
    ----------
    path : path-like
    mapping : dict, optional
        ``{channel name or 0-based index: muscle, "knee_angle"/"torque"/"force", or "-" to drop}``
        for channels whose names are not muscle names (e.g. ``{"prox_EMG": "VL"}``).
    rate_hz : float, optional
        EMG sampling rate in Hz, for formats that do not carry it (generic CSV without a time
        column; UCI files, default 1000 Hz).
    fmt : str, optional
        Force a reader: ``leeds-csv``, ``uci``, ``spike2``, ``c3d``, ``edf``, ``csv``.
    unit : str, optional
        EMG unit in the file (``V``, ``mV``, ``uV``) when the file does not say or says wrongly.
    **options
        Reader options: ``required_muscles`` (InputError if missing), ``unknown_channels``
        (``"error"`` default, ``"keep"`` under their own names, ``"ignore"``),
        ``torque_nm_per_unit``, ``force_n_per_unit``, ``knee_angle_convention``
        (``"flexion"`` default, ``"internal"``, ``"extension"``), ``time_column``, ``time_unit``,
        ``delimiter``, ``columns`` (generic CSV), ``sheet``, ``columns`` (Excel). An option the
        chosen reader does not take is an InputError.
    subject : str, optional
        The subject of the recording, overriding the file's; without it and without one in the
        file, the recording is its own subject (:func:`own_subject`), with a warning.

    Returns
    -------
    Recording
        EMG in volts, canonical muscle names, aux signals in degrees of flexion / N·m / N.

    Examples
    --------
    A CSV export with a time column in seconds and one column per muscle, in volts; the subject
    and the knee angle come from the file name:

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "p1_60deg.csv"
    >>> t = np.arange(4000) / 2000.0
    >>> emg = 1e-4 * np.sin(2 * np.pi * 97 * t)
    >>> rows = [f"{a:.6f},{b:.8f},{-b:.8f}" for a, b in zip(t, emg)]
    >>> _ = path.write_text("\\n".join(["time,RF,VL", *rows, ""]))
    >>> recording = read(path)
    >>> recording.muscles, recording.rate_hz, recording.knee_angle_deg, recording.subject
    (('RF', 'VL'), 2000.0, 60.0, 'p1')
    """
    path = check_file(path)
    fmt, reader, given = _reader_and_options(path, fmt, {"mapping": mapping, "rate_hz": rate_hz, "unit": unit,
                                                         **options})
    recording = _call_reader(reader, path, fmt, given)
    return with_subject(recording, subject)


def _reader_and_options(path, fmt, given: dict):
    """The format, its reader and the options given (not None); InputError for an option the
    reader does not take."""
    fmt = detect_format(path) if fmt is None else FORMAT_ALIASES.get(str(fmt).lower(), str(fmt).lower())
    reader = reader_for(fmt)
    accepted = inspect.signature(reader).parameters
    for name, value in given.items():
        if value is not None and name not in accepted:
            if name == "rate_hz":
                raise InputError("rate_hz", f"{fmt} files carry their own sampling rate; do not give rate_hz")
            allowed = ", ".join(p for p in accepted if p != "path")
            raise InputError(name, f"not an option of the {fmt} reader (its options: {allowed})")
    return fmt, reader, {k: v for k, v in given.items() if v is not None}


def _call_reader(reader, path, fmt, options):
    try:
        return reader(path, **options)
    except (OSError, UnicodeDecodeError) as error:
        # a permission problem, a vanished file, or bytes that are not text where text was expected
        reason = getattr(error, "strerror", None) or str(error)
        raise InputError(path, f"cannot be read as a {fmt} file: {reason}") from None


def read_recordings(path, *, subject=None, fmt=None, **options) -> list:
    """Every recording of one file: one for most formats, one per sheet for a workbook read without
    ``sheet`` (parsed once; options as for :func:`read`)."""
    path = check_file(path)
    fmt, reader, given = _reader_and_options(path, fmt, options)
    if fmt == "xlsx" and given.get("sheet") is None:
        from synergysim.io.excel import read_workbook

        found = _call_reader(read_workbook, path, fmt, given)
        return [with_subject(recording, subject) for recording in found]
    return [with_subject(_call_reader(reader, path, fmt, given), subject)]


__all__ = ["READERS", "RECORDING_EXTENSIONS", "detect_format", "own_subject", "read", "read_recordings", "read_study",
           "reader_for"]
