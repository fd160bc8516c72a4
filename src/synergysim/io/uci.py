"""Reader for the UCI "EMG dataset in Lower Limb" text files (Sanchez & Sotelo, UCI ML Repository).

Each file (e.g. ``3Asen.txt``: subject 3, ``A`` abnormal / ``N`` normal, exercise ``sen`` =
sentado, sitting leg extension; ``pie`` = de pie, standing leg flexion; ``mar`` = marcha, gait)
starts with header lines::

    File Name: sentado.log
    Channel 4: 'Recto Femoral', 38971 values, engineering units: mV, no filters.
    ...
    Channel 8: 'Flexo-Extension', 38971 values, engineering units: deg, no filters.

then a blank line and tab-separated columns: RF, BF, VM, ST surface EMG in mV and the knee
goniometer in degrees, recorded at 1000 Hz (Biometrics DataLOG, as the dataset description says).
Some files say of the goniometer "N values, ..., extrapolated from 50 to 1000 samples per second":
the column then holds N x 1000/50 samples at 1000 Hz, which may differ from the EMG length.

Knee-angle convention: the goniometer already gives flexion, 0 = straight, positive = flexed. The
data show it: the sitting leg-extension files start at rest with the knee flexed (3Asen: 87 deg)
and extend toward 0 (minimum 9.9 deg); gait files range about 0-60 deg (the usual swing-phase
knee flexion); standing knee flexion reaches about 100-120 deg. Values slightly below 0 (down to
-1 deg) are goniometer offset or slight hyper-extension. So the reader keeps the values as they
are (``metadata['knee_angle_conversion'] = 'none'``); ``knee_angle_convention`` can say otherwise.
"""

from __future__ import annotations

import re

import numpy as np

from synergysim.errors import InputError
from synergysim.io._common import check_file, convert_channels, finish_recording, is_voltage_unit, resolve_channels
from synergysim.io._table import _is_number

FORMAT = "uci"
#: Sampling rate of the dataset (UCI "EMG dataset in Lower Limb" description: DataLOG at 1000 Hz).
UCI_RATE_HZ = 1000.0

_CHANNEL = re.compile(
    r"^\s*Channel\s+(?P<number>\d+)\s*:\s*'(?P<label>[^']*)'\s*,\s*(?P<count>\d+)\s+values\s*,"
    r"\s*engineering units\s*:\s*(?P<unit>[^,]*?)\s*(?:,(?P<rest>.*))?$",
    flags=re.IGNORECASE,
)
_EXTRAPOLATED = re.compile(r"extrapolated from\s+(\d+(?:\.\d+)?)\s+to\s+(\d+(?:\.\d+)?)\s+samples", re.IGNORECASE)
_FILE_NAME = re.compile(r"^(?P<subject>\d+)(?P<group>[AN])(?P<exercise>mar|pie|sen)", re.IGNORECASE)
_EXERCISES = {"mar": ("gait", "walking (marcha)"), "pie": ("standing", "standing leg flexion (de pie)"),
              "sen": ("sitting", "sitting leg extension (sentado)")}


def looks_like(first_line: str) -> bool:
    return first_line.strip().lower().startswith("file name:") or bool(_CHANNEL.match(first_line))


def _read_header(path):
    channels, file_name, n_header = [], None, 0
    with open(path, encoding="latin-1") as handle:
        for line in handle:
            n_header += 1
            text = line.strip()
            if text.lower().startswith("file name:"):
                file_name = text.split(":", 1)[1].strip()
                continue
            match = _CHANNEL.match(text)
            if match:
                channels.append(match.groupdict())
                continue
            if text == "":
                if channels:
                    break
                continue
            n_header -= 1  # a data line: the header had no blank line after it
            break
    if not channels:
        raise InputError(path, "no 'Channel N: ...' header lines: not a UCI lower-limb EMG file")
    return file_name, channels, n_header


def read_uci(path, *, mapping=None, rate_hz=None, unit=None, unknown_channels="error", required_muscles=None,
             knee_angle_convention="flexion"):
    """Read one UCI "EMG dataset in Lower Limb" file.

    Parameters
    ----------
    rate_hz : float, optional
        Sampling rate; default the dataset's 1000 Hz (:data:`UCI_RATE_HZ`).
    unit : str, optional
        EMG unit overriding the header's (``mV`` in the real files).
    mapping, unknown_channels, required_muscles, knee_angle_convention
        As for :func:`synergysim.io.read`.

    Returns
    -------
    Recording
        EMG in volts (4 muscles RF, BF, VM, ST in the real files), the goniometer as aux
        ``knee_angle`` in degrees of flexion at the same rate; the EMG length is the header's
        "N values". ``subject`` (``3A``), ``position`` (``sitting``/``standing``/``gait``) from
        the file name.
    """
    import pandas as pd

    path = check_file(path)
    file_name, channels, n_header = _read_header(path)
    rate = UCI_RATE_HZ if rate_hz is None else float(rate_hz)
    try:
        frame = pd.read_csv(path, sep="\t", header=None, skiprows=n_header, skip_blank_lines=True,
                            dtype=str, keep_default_na=False, na_filter=False, encoding="latin-1")
    except pd.errors.EmptyDataError:
        raise InputError(path, "the header is there but the file has no data rows") from None
    except pd.errors.ParserError as error:
        raise InputError(path, f"the data rows are not a tab-separated table: {error}") from None
    if frame.shape[1] != len(channels):
        raise InputError(path, f"the header names {len(channels)} channels but the rows have {frame.shape[1]} "
                         "columns")
    labels = [c["label"] for c in channels]
    roles = resolve_channels(labels, source=path, mapping=mapping, unknown_channels=unknown_channels)
    first_data_line = n_header + 1
    columns, counts = [], []
    for channel, role in zip(channels, roles):
        expected = int(channel["count"])
        extrapolated = _EXTRAPOLATED.search(channel.get("rest") or "")
        if extrapolated:
            expected = int(round(expected * float(extrapolated.group(2)) / float(extrapolated.group(1))))
        texts = frame.iloc[:, role.index].str.strip().to_numpy()
        filled = np.flatnonzero(texts != "")
        n_filled = 0 if len(filled) == 0 else int(filled[-1]) + 1
        if n_filled < expected:
            raise InputError(path, f"the file is truncated: channel {role.label!r} has {n_filled} values, the "
                             f"header says {expected}")
        try:
            values = texts[:expected].astype(float)
        except ValueError:
            bad = next(i for i, t in enumerate(texts[:expected]) if not _is_number(t))
            cell = texts[bad]
            what = "an empty cell" if cell == "" else f"a non-numeric value {cell!r}"
            raise InputError(path, f"channel {role.label!r} has {what} at line {bad + first_data_line}") from None
        bad = ~np.isfinite(values)
        if bad.any():
            raise InputError(path, f"channel {role.label!r} has a NaN or infinite value at line "
                             f"{int(np.argmax(bad)) + first_data_line}")
        columns.append(values)
        counts.append(expected)

    emg_roles = [r for r in roles if r.kind == "emg"
                 or (r.kind == "unknown" and is_voltage_unit(unit or channels[r.index]["unit"]))]
    if not emg_roles:
        raise InputError(path, "no EMG channel found")
    emg_counts = {counts[r.index] for r in emg_roles}
    if len(emg_counts) > 1:
        raise InputError(path, f"the EMG channels have different lengths ({sorted(emg_counts)})")
    emg_units = {channels[r.index]["unit"] for r in emg_roles}
    rows, aux, notes = convert_channels(
        roles, emg_roles, lambda i: (labels[i], columns[i], rate, channels[i]["unit"]), source=path, unit=unit,
        knee_angle_convention=knee_angle_convention)
    emg = np.vstack(rows)

    condition = {}
    metadata = {
        "emg_unit_in_file": unit or ", ".join(sorted(emg_units)),
        "channel_labels": {r.name: r.label for r in roles if r.kind != "drop"},
        "header_file_name": file_name,
        "header_values": {c["label"]: int(c["count"]) for c in channels},
        "rate_source": "rate_hz option" if rate_hz is not None else "UCI dataset description (1000 Hz)",
        "knee_angle_conversion": "none: the goniometer gives flexion, 0 = straight (see synergysim.io.uci)"
        if knee_angle_convention == "flexion" else f"from the {knee_angle_convention} convention",
    }
    if notes:
        metadata["assumed_units"] = notes
    match = _FILE_NAME.match(path.stem)
    if match:
        position, exercise = _EXERCISES[match.group("exercise").lower()]
        condition = {"subject": f"{match.group('subject')}{match.group('group').upper()}", "position": position}
        metadata["group"] = "abnormal (knee pathology)" if match.group("group").upper() == "A" else "normal"
        metadata["exercise"] = exercise
    return finish_recording(
        emg=emg, rate_hz=rate, muscles=[r.name for r in emg_roles], source=path, fmt=FORMAT, aux=aux,
        metadata=metadata, required_muscles=required_muscles, **condition,
    )

