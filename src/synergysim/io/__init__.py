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
=============  ==================  =====================================================

The format libraries (neo, ezc3d, pyedflib) are imported only when their reader runs.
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
}
FORMAT_ALIASES = {"leeds": "leeds-csv", "smr": "spike2", "bdf": "edf", "tsv": "csv", "generic": "csv",
                  "generic-csv": "csv", "txt": "csv"}
_EXTENSIONS = {".smr": "spike2", ".c3d": "c3d", ".edf": "edf", ".bdf": "edf", ".csv": "csv", ".tsv": "csv",
               ".txt": "csv"}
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
    from synergysim.io import c3d, edf, leeds_csv, spike2, uci

    path = check_file(path)
    with open(path, "rb") as handle:
        head = handle.read(4096)
    if spike2.looks_like(head):
        return "spike2"
    if edf.looks_like(head):
        return "edf"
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


def read(path, *, mapping=None, rate_hz=None, fmt=None, unit=None, **options):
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
        ``delimiter`` (generic CSV). An option the chosen reader does not take is an InputError.

    Returns
    -------
    Recording
        EMG in volts, canonical muscle names, aux signals in degrees of flexion / N·m / N.

    Examples
    --------
    >>> recording = read("p1_60deg.csv")  # doctest: +SKIP
    >>> recording.muscles, recording.rate_hz  # doctest: +SKIP
    (('RF', 'VL', 'VM', 'ST', 'BF', 'MG', 'TA'), 2000.0)
    """
    path = check_file(path)
    fmt = detect_format(path) if fmt is None else FORMAT_ALIASES.get(str(fmt).lower(), str(fmt).lower())
    reader = reader_for(fmt)
    given = {"mapping": mapping, "rate_hz": rate_hz, "unit": unit, **options}
    accepted = inspect.signature(reader).parameters
    for name, value in given.items():
        if value is not None and name not in accepted:
            if name == "rate_hz":
                raise InputError("rate_hz", f"{fmt} files carry their own sampling rate; do not give rate_hz")
            allowed = ", ".join(p for p in accepted if p != "path")
            raise InputError(name, f"not an option of the {fmt} reader (its options: {allowed})")
    try:
        return reader(path, **{k: v for k, v in given.items() if v is not None})
    except (OSError, UnicodeDecodeError) as error:
        # a permission problem, a vanished file, or bytes that are not text where text was expected
        reason = getattr(error, "strerror", None) or str(error)
        raise InputError(path, f"cannot be read as a {fmt} file: {reason}") from None


__all__ = ["READERS", "RECORDING_EXTENSIONS", "detect_format", "read", "read_study", "reader_for"]
