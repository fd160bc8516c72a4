"""Reader and writer of the Leeds study CSV: one recording per file, a ``Times`` column and one column per muscle.

The layout of the lab that recorded the paper's data (Feldotto et al. 2022, Sec. 2.1): first row
quoted column names ``"Times","RF","VL","VM","ST","BF","MG","TA"``, ``Times`` in seconds, EMG in
volts, about 2000 Hz; file names contain ``_<angle>deg`` (e.g. ``p1_60deg.csv``). The sampling rate
is taken from the ``Times`` column, which must be strictly increasing and uniform within 5 %.
A lab with a dynamometer adds ``Torque`` (N·m, knee extension positive) and ``Angle`` (degrees of
knee flexion) columns, kept as the recording's ``torque`` and ``knee_angle`` signals.

:func:`write_leeds_csv` writes a :class:`~synergysim.recording.Recording` in this layout (the
synthetic study's files, :mod:`synergysim.simulation`); :func:`read_leeds_csv` reads it back with
the same samples (at the file's resolution), muscle names, rate and dynamometer columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synergysim._atomic import atomic_open
from synergysim.errors import InputError
from synergysim.io._common import (
    aux_to_convention, check_emg_volts, check_file, condition_from_file_name, finish_recording, make_aux,
    resolve_channels, role_warnings, split_unit_suffix, volts_per_unit_option,
)
from synergysim.io._table import read_numeric_table
from synergysim.recording import MAX_EMG_V

FORMAT = "leeds-csv"
TIME_LABELS = ("times", "time")
#: Largest time accepted in a time column, seconds (a week: more is a corrupt value, not a recording).
MAX_TIME_S = 7 * 24 * 3600.0
#: Largest allowed deviation of one sampling interval from the median interval (fraction).
UNIFORM_TOLERANCE = 0.05
#: Units of the layout's dynamometer columns when their names give none (``"Torque (N.mm)"`` says its own).
LAYOUT_UNITS = {"torque": "N·m", "knee_angle": "deg"}
#: The layout's dynamometer columns: (column label, the recording's signal name).
LAYOUT_COLUMNS = (("Torque", "torque"), ("Angle", "knee_angle"))
#: Decimals written: Times 6 when the sample period is a whole number of microseconds (exact), else
#: 9; EMG 7 (0.1 uV, in volts); Torque and Angle 2 (0.01 N·m, 0.01 degrees).
TIME_DECIMALS, TIME_DECIMALS_INEXACT, EMG_DECIMALS, AUX_DECIMALS = 6, 9, 7, 2


def looks_like(first_line: str) -> bool:
    """True when the first line is a Leeds header (first field ``Times``, comma separated)."""
    fields = [f.strip().strip('"').strip() for f in first_line.split(",")]
    return len(fields) >= 2 and fields[0].lower() in TIME_LABELS


def rate_from_times(times: np.ndarray, *, source, column: str = "Times", first_line: int = 2) -> float:
    """Sampling rate in Hz from a time column in seconds; InputError if not increasing or not uniform."""
    if len(times) < 2:
        raise InputError(source, f"the {column} column has fewer than 2 samples")
    times = np.asarray(times, dtype=float)
    huge = np.flatnonzero(~np.isfinite(times) | (np.abs(times) > MAX_TIME_S))
    if len(huge):
        i = int(huge[0])
        raise InputError(source, f"the {column} column has the time {times[i]:g} s at line {i + first_line}, not a "
                         "time in a recording (corrupt?)")
    steps = np.diff(times)
    not_increasing = np.flatnonzero(steps <= 0)
    if len(not_increasing):
        i = int(not_increasing[0])
        raise InputError(source, f"the {column} column is not strictly increasing: line {i + first_line + 1} "
                         f"has {times[i + 1]:g} s after {times[i]:g} s")
    median = float(np.median(steps))
    deviation = np.abs(steps - median) / median
    worst = int(np.argmax(deviation))
    if deviation[worst] > UNIFORM_TOLERANCE:
        raise InputError(source, f"the {column} column is not uniformly sampled: the step at line "
                         f"{worst + first_line + 1} is {steps[worst]:g} s, the median step {median:g} s")
    return (len(times) - 1) / float(times[-1] - times[0])


def read_leeds_csv(path, *, mapping=None, unit="V", unknown_channels="error", required_muscles=None):
    """Read one Leeds study CSV.

    Parameters
    ----------
    path : path-like
    mapping : dict, optional
        ``{column name or 0-based index: muscle}`` for columns that are not muscle names.
    unit : str, default="V"
        Unit of the EMG values in the file (``V``, ``mV``, ``uV``); stored in volts.
    unknown_channels : {"error", "keep", "ignore"}, default="error"
    required_muscles : sequence of str, optional
        InputError if any is missing.

    Returns
    -------
    Recording
        ``format="leeds-csv"``; EMG in volts at the rate of the ``Times`` column; ``subject`` and
        ``knee_angle_deg`` from the file name when it has them (``p1_60deg.csv``).
    """
    path = check_file(path)
    labels, values, first_data_line = read_numeric_table(path, delimiter=",", header=True)
    if labels[0].strip().lower() not in TIME_LABELS:
        raise InputError(path, f"the first column must be Times (seconds), got {labels[0]!r}")
    rate_hz = rate_from_times(values[:, 0], source=path, column=labels[0], first_line=first_data_line)
    # the layout's dynamometer columns: Torque (N·m, knee extension positive), Angle (degrees of knee flexion)
    layout = {label: name for label, name in LAYOUT_COLUMNS if label in labels[1:]}
    mapping = {**layout, **(mapping or {})} if layout else mapping
    roles = resolve_channels(labels[1:], source=path, mapping=mapping, unknown_channels=unknown_channels)
    kept = [r for r in roles if r.kind in ("emg", "unknown")]
    aux_roles = [r for r in roles if r.kind in ("aux", "signal")]
    odd = [r for r in aux_roles if r.kind == "signal" or r.name not in LAYOUT_UNITS]
    if odd:
        raise InputError(path, f"column {odd[0].label!r} is not EMG; a Leeds CSV holds EMG columns and the dynamometer's "
                         "Torque and Angle (read it with fmt='csv' and a mapping)")
    aux, notes = {}, {}
    for role in aux_roles:
        data, aux_unit = aux_to_convention(role.name, values[:, role.index + 1],
                                           split_unit_suffix(role.label)[1] or LAYOUT_UNITS[role.name], source=path,
                                           label=role.label, notes=notes)
        aux[role.name] = make_aux(role.name, data, rate_hz, aux_unit)
    scale = volts_per_unit_option(unit)
    # one row per channel, each row contiguous (the EMG steps read a channel at a time)
    emg = np.ascontiguousarray(values[:, [r.index + 1 for r in kept]].T) * scale
    if emg.size and max(emg.max(), -emg.min()) > MAX_EMG_V:  # only then look for the first column and line
        for role, row in zip(kept, emg):
            check_emg_volts(row, source=path, what=f"column {role.label!r}", line_of=lambda i: i + first_data_line)
    metadata = {
        "emg_unit_in_file": unit,
        "channel_labels": {r.name: r.label for r in kept + aux_roles},
        "time_start_s": float(values[0, 0]),
        **({"assumed_units": notes} if notes else {}),
    }
    return finish_recording(
        emg=emg, rate_hz=rate_hz, muscles=[r.name for r in kept], source=path, fmt=FORMAT, aux=aux,
        metadata=metadata, required_muscles=required_muscles, warnings=role_warnings(roles),
        **condition_from_file_name(path),
    )


#: Rows formatted at a time (bounds the memory of the formatted text, about 100 bytes a row).
ROWS_PER_CHUNK = 1 << 17


def _columns(recording) -> tuple[list[str], list[tuple[np.ndarray, int]]]:
    """The layout's column names, and its columns in blocks of equal decimals: (values (n, columns), decimals).

    The blocks are the Times (see :func:`format_leeds_csv`), the EMG (volts) and the dynamometer's
    Torque and Angle, in the file's column order.
    """
    period_us = 1e6 / recording.rate_hz
    exact = abs(period_us - round(period_us)) < 1e-9
    times = np.arange(recording.n_samples) * (round(period_us) * 1e-6) if exact else recording.times()
    extra = [(label, recording.aux[name].data) for label, name in LAYOUT_COLUMNS if name in recording.aux]
    names = ["Times", *recording.muscles, *(e[0] for e in extra)]
    blocks = [(np.asarray(times, dtype=float)[:, None], TIME_DECIMALS if exact else TIME_DECIMALS_INEXACT)]
    if len(recording.muscles):
        blocks.append((np.asarray(recording.emg, dtype=float).T, EMG_DECIMALS))
    if extra:
        blocks.append((np.column_stack([np.asarray(e[1], dtype=float) for e in extra]), AUX_DECIMALS))
    return names, blocks


#: The 10,000 four-digit strings ``0000`` ... ``9999`` in ASCII, one uint32 each (its bytes in order).
_FOUR_DIGITS = np.frombuffer("".join(f"{i:04d}" for i in range(10000)).encode("ascii"), dtype=np.uint32)
_BLANK, _MINUS, _POINT = ord(" "), ord("-"), ord(".")


def _rounded(values: np.ndarray, decimals: int) -> tuple[np.ndarray, np.ndarray]:
    """``|values|`` in units of ``10**-decimals`` rounded as ``"%.{decimals}f"`` rounds, and where that is unsure.

    ``%`` rounds the exact binary value half to even. The value scaled by ``10**decimals`` (a power of
    ten that float64 holds exactly) differs from the exact product by at most 2**-52 of itself, so
    rounding it to the nearest integer gives ``%``'s digits unless it lies within that of a half
    (an exact tie included: the product then holds it exactly). Those values are unsure, and so
    are NaN, infinities and values too large to scale exactly (their margin exceeds a half).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # inf and NaN compare False below: unsure
        scaled = np.abs(values * 10.0 ** decimals)
        units = np.rint(scaled)
        # the margin to the nearest half: scaled - units is exact (Sterbenz), and so is 0.5 less it where small
        sure = 0.5 - np.abs(scaled - units) > scaled * 2.0 ** -52
    unsure = ~sure
    if unsure.any():
        units[unsure] = 0.0
    return units.astype(np.int64), unsure


def _print_block(region: np.ndarray, values: np.ndarray, units: np.ndarray, decimals: int) -> None:
    """Print ``values`` (n, columns), rounded to ``units`` of ``10**-decimals`` (:func:`_rounded`), into
    ``region`` (n, columns, width) of the row table.

    Each column's field: the sign (``-`` or a blank), the integer digits with blanks for its leading
    zeros, the point (already in the table), the decimals, the separator (already in the table);
    deleting the blanks leaves what ``%`` prints. A negative value gets its ``-`` even when it
    rounds to zero (``-0.00``), as from ``%``.
    """
    n_digits = region.shape[2] - 3
    n_groups = -(-n_digits // 4)
    digits = np.empty(units.shape + (n_groups,), dtype=np.uint32)  # four digits a word, most significant first
    rest = units.astype(np.int32) if n_digits < 10 else units  # int32 divides several times faster
    for group in range(n_groups - 1, 0, -1):
        high = rest // 10000
        digits[..., group] = _FOUR_DIGITS[rest - high * 10000]
        rest = high
    digits[..., 0] = _FOUR_DIGITS[rest]
    digits = digits.view(np.uint8)[..., 4 * n_groups - n_digits:]
    n_integer = n_digits - decimals
    region[..., 0] = _BLANK + (_MINUS - _BLANK) * np.signbit(values).view(np.uint8)
    region[..., 1:1 + n_integer] = digits[..., :n_integer]
    for k in range(n_integer - 1):  # a leading zero of the integer part (never its units digit)
        np.copyto(region[..., 1 + k], _BLANK, where=units < 10 ** (n_digits - 1 - k))
    region[..., 2 + n_integer:2 + n_digits] = digits[..., n_integer:]


def leeds_csv_chunks(recording):
    """The bytes of ``recording``'s Leeds CSV (:func:`format_leeds_csv`), chunk by chunk.

    The values are printed by numpy into a table of fixed-width fields a block of rows at a time
    (:func:`_print_block`), the blanks of the table deleted; a row holding a value that cannot be
    printed so with certainty (a near tie of the rounding, NaN, ...) is printed by ``%`` instead.
    The bytes are those of ``%`` formatting every row, the writer's reference
    (``tests/io/test_leeds_csv_writer.py`` holds them to it).
    """
    names, blocks = _columns(recording)
    yield (",".join(f'"{name}"' for name in names) + "\n").encode("utf-8")
    row = ",".join(f"%.{decimals}f" for values, decimals in blocks for _ in range(values.shape[1])) + "\n"
    n_rows = len(blocks[0][0])
    for first in range(0, n_rows, ROWS_PER_CHUNK):
        chunk = [(values[first:first + ROWS_PER_CHUNK], decimals) for values, decimals in blocks]
        rounded = [_rounded(values, decimals) for values, decimals in chunk]
        # each block's field width: sign, integer digits (at least one), point, decimals, separator
        widths = [max(len(str(int(units.max()))), decimals + 1) + 3 for (units, _), (_, decimals) in zip(rounded, chunk)]
        template = b"".join((b" " * (w - decimals - 2) + b"." + b"0" * decimals + b",") * values.shape[1]
                            for (values, decimals), w in zip(chunk, widths))[:-1] + b"\n"
        table = np.empty((len(chunk[0][0]), len(template)), dtype=np.uint8)
        table[:] = np.frombuffer(template, dtype=np.uint8)
        start = 0
        for (values, decimals), (units, _), width in zip(chunk, rounded, widths):
            stop = start + width * values.shape[1]
            _print_block(table[:, start:stop].reshape(len(table), values.shape[1], width), values, units, decimals)
            start = stop
        unsure = np.column_stack([flagged for _, flagged in rounded]).any(axis=1)
        text = table.tobytes().translate(None, b" ")
        if not unsure.any():
            yield text
            continue
        # where each row ends in the text: the table's width less the row's blanks
        ends = np.cumsum(table.shape[1] - np.count_nonzero(table == _BLANK, axis=1)).tolist()
        text, done = memoryview(text), 0
        everything = np.column_stack([values for values, _ in chunk])
        for i in np.flatnonzero(unsure).tolist():
            yield text[done:ends[i - 1] if i else 0]
            yield (row % tuple(everything[i].tolist())).encode("ascii")
            done = ends[i]
        yield text[done:]


def format_leeds_csv(stream, recording) -> None:
    """Write ``recording`` in the Leeds layout to a text ``stream``.

    First row the quoted names ``"Times","RF",...`` (the recording's muscles, then ``"Torque"``
    and ``"Angle"`` when it has the ``torque`` and ``knee_angle`` signals), then one row per
    sample: Times in seconds from 0 (6 decimals when the sample period is a whole number of
    microseconds, which makes the column exact, else 9), EMG in volts with 7 decimals (0.1 uV),
    torque (N·m, knee extension positive) and angle (degrees of knee flexion) with 2. Each value
    is printed as Python's ``"%.7f"`` (etc.) prints it: rounded half to even from its exact
    binary value, ``-0.0000000`` for a negative that rounds to zero, ``nan``/``inf`` as such.
    """
    for chunk in leeds_csv_chunks(recording):
        stream.write(bytes(chunk).decode("utf-8"))


def write_leeds_csv(path, recording) -> None:
    """Write ``recording`` as a Leeds study CSV at ``path`` (see :func:`format_leeds_csv`).

    The file is written to a temporary file beside ``path`` and moved into place
    (:func:`synergysim._atomic.atomic_open`), so a reader never sees half a file; its folder is
    created. The recording's aux signals other than ``torque`` and ``knee_angle`` have no column
    in the layout, and those two must be sampled with the EMG in the layout's units (N·m,
    degrees): InputError, not a file that reads back as something else. OS errors propagate (the
    caller knows what it was writing).
    """
    path = Path(path)
    odd = sorted(set(recording.aux) - {name for _, name in LAYOUT_COLUMNS})
    if odd:
        raise InputError(path, f"the Leeds layout has no column for the signal(s) {', '.join(odd)} "
                         "(only Torque and Angle beside the EMG)")
    for name, signal in recording.aux.items():
        if signal.rate_hz != recording.rate_hz or len(signal.data) != recording.n_samples:
            raise InputError(path, f"the {name} signal ({len(signal.data)} samples at {signal.rate_hz:g} Hz) is not "
                             f"sampled with the EMG ({recording.n_samples} at {recording.rate_hz:g} Hz)")
        if signal.unit != LAYOUT_UNITS[name]:
            raise InputError(path, f"the {name} signal is in {signal.unit}; the layout's column is in "
                             f"{LAYOUT_UNITS[name]}")
    with atomic_open(path, "wb") as stream:
        for chunk in leeds_csv_chunks(recording):
            stream.write(chunk)
