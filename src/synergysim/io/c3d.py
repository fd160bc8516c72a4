"""Reader for the analog channels of C3D files, through ``ezc3d``.

EMG channels are the analog channels whose ``ANALOG:LABELS`` are muscle names (or ``mapping``);
knee angle / torque / force analog channels become aux signals (at the analog rate). Units come
from ``ANALOG:UNITS``; ezc3d returns the analog values already scaled (``ANALOG:SCALE``,
``GEN_SCALE``, ``OFFSET``). Marker (point) data are not read. ``EVENT:TIMES`` (minutes, seconds)
/ ``LABELS`` / ``CONTEXTS`` become events named ``"<context> <label>"``.
"""

from __future__ import annotations

import numpy as np

from synergysim.errors import InputError
from synergysim.io._common import check_file, convert_channels, finish_recording, is_voltage_unit, resolve_channels
from synergysim.recording import Event

FORMAT = "c3d"


def looks_like(head: bytes) -> bool:
    """Byte 2 of every C3D file is 0x50 (the header's key); byte 1 points to the parameter block."""
    return len(head) >= 512 and head[1] == 0x50 and head[0] >= 2


def check_c3d_size(path) -> None:
    """InputError if the file is shorter than its header says (ezc3d can hang or read silently less).

    The C3D header (512 bytes, 16-bit words; Motion Lab Systems, "The C3D File Format User Guide")
    gives the parameter block (byte 1), points per frame (word 2), analog samples per frame
    (word 3), first/last frame (words 4-5), the scale whose sign says float/integer storage
    (words 7-8) and the data start block (word 9); the processor type (84 Intel, 85 DEC, 86 MIPS)
    is byte 4 of the parameter section.
    """
    import struct

    size = path.stat().st_size
    with open(path, "rb") as handle:
        header = handle.read(512)
        if len(header) < 512:
            raise InputError(path, f"the file is truncated: {size} bytes, shorter than a C3D header (512)")
        parameter_start = (header[0] - 1) * 512
        handle.seek(parameter_start)
        parameter_head = handle.read(4)
    if len(parameter_head) < 4:
        raise InputError(path, f"the file is truncated: {size} bytes, the parameters start at byte {parameter_start}")
    endian = ">" if parameter_head[3] == 86 else "<"
    words = struct.unpack(f"{endian}256h", header)
    n_points, n_analog, first, last = words[1], words[2], words[3], words[4]
    if parameter_head[3] == 85:  # DEC (VAX) float: the sign is the top bit of the first 16-bit word
        stored_as_float = bool(header[13] & 0x80)
    else:
        stored_as_float = struct.unpack(f"{endian}f", header[12:16])[0] < 0
    data_start = (words[8] - 1) * 512
    n_frames = (last & 0xFFFF) - (first & 0xFFFF) + 1
    if n_frames <= 0 or last == -1 or words[8] <= 0:
        return  # long files keep the frame count elsewhere: leave it to ezc3d
    bytes_per_value = 4 if stored_as_float else 2
    expected = data_start + n_frames * (4 * n_points + n_analog) * bytes_per_value
    if size < parameter_start + 512 or size < expected:
        raise InputError(path, f"the file is truncated: {size} bytes, its header describes {expected}")


def _value(parameters, group, name, default=None):
    try:
        return parameters[group][name]["value"]
    except (KeyError, TypeError):
        return default


def read_c3d(path, *, mapping=None, unit=None, unknown_channels="error", required_muscles=None,
             torque_nm_per_unit=None, force_n_per_unit=None, knee_angle_convention="flexion"):
    """Read the analog channels of a C3D file.

    Parameters
    ----------
    mapping : dict, optional
        ``{analog label or 0-based index: muscle, aux name or "-"}``.
    unit : str, optional
        EMG unit when ``ANALOG:UNITS`` is missing or wrong.
    torque_nm_per_unit, force_n_per_unit, unknown_channels, required_muscles, knee_angle_convention
        As for :func:`synergysim.io.spike2.read_spike2`.

    Returns
    -------
    Recording
        EMG in volts at ``ANALOG:RATE``; events in seconds.
    """
    import ezc3d

    path = check_file(path)
    check_c3d_size(path)
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as error:  # ezc3d raises RuntimeError/IOError on broken files
        raise InputError(path, f"not a readable C3D file ({type(error).__name__}: {error})") from None
    parameters = c3d["parameters"]
    analogs = np.asarray(c3d["data"]["analogs"], dtype=float)
    labels = [str(s).strip() for s in (_value(parameters, "ANALOG", "LABELS") or [])]
    if analogs.size == 0 or not labels:
        raise InputError(path, "the C3D file has no analog channels")
    data = analogs[0] if analogs.ndim == 3 else analogs
    if data.shape[0] != len(labels):
        raise InputError(path, f"ANALOG:LABELS names {len(labels)} channels but there are {data.shape[0]}")
    rate_values = _value(parameters, "ANALOG", "RATE")
    if rate_values is None or len(np.atleast_1d(rate_values)) == 0:
        raise InputError(path, "the C3D file does not give ANALOG:RATE")
    rate = float(np.atleast_1d(rate_values)[0])
    units = [str(u).strip() for u in (_value(parameters, "ANALOG", "UNITS") or [])]
    units += [""] * (len(labels) - len(units))

    roles = resolve_channels(labels, source=path, mapping=mapping, unknown_channels=unknown_channels)
    emg_roles = [r for r in roles
                 if r.kind == "emg" or (r.kind == "unknown" and is_voltage_unit(unit or units[r.index]))]
    rows, aux, notes = convert_channels(
        roles, emg_roles, lambda i: (labels[i], data[i], rate, units[i]), source=path, unit=unit,
        torque_nm_per_unit=torque_nm_per_unit, force_n_per_unit=force_n_per_unit,
        knee_angle_convention=knee_angle_convention)

    events = []
    times = _value(parameters, "EVENT", "TIMES")
    if times is not None and np.size(times):
        times = np.asarray(times, dtype=float).reshape(2, -1)
        event_labels = list(_value(parameters, "EVENT", "LABELS") or [])
        contexts = list(_value(parameters, "EVENT", "CONTEXTS") or [])
        for i in range(times.shape[1]):
            label = str(event_labels[i]).strip() if i < len(event_labels) else f"event {i + 1}"
            context = str(contexts[i]).strip() if i < len(contexts) else ""
            events.append(Event(name=f"{context} {label}".strip(), time_s=float(times[0, i] * 60 + times[1, i])))
        first_frame = c3d["header"]["points"].get("first_frame", 0)
        point_rate = float(np.atleast_1d(_value(parameters, "POINT", "RATE", [0]))[0] or 0)
        if first_frame and point_rate:
            # C3D event times are from the start of the capture, frame 1; the analogs start at first_frame
            offset = first_frame / point_rate
            events = [Event(e.name, e.time_s - offset) for e in events]

    metadata = {
        "emg_unit_in_file": unit or ", ".join(sorted({units[r.index] for r in emg_roles})),
        "channel_labels": {r.name: r.label for r in roles if r.kind != "drop"},
        "channel_units_in_file": dict(zip(labels, units)),
        "n_points": int(c3d["header"]["points"].get("size", 0)),
    }
    if notes:
        metadata["assumed_units"] = notes
    return finish_recording(
        emg=np.vstack(rows) if rows else np.empty((0, data.shape[1])), rate_hz=rate,
        muscles=[r.name for r in emg_roles], source=path, fmt=FORMAT, aux=aux, events=events,
        metadata=metadata, required_muscles=required_muscles,
    )
