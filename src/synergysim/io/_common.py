"""What every reader shares: file checks, unit conversion, and which channel is which.

A reader parses its format into channels ``(label, data, rate_hz, unit)``; the helpers here decide
which channels are EMG (by muscle name, :func:`synergysim.recording.canonical_muscle_name`, or the
user's ``mapping``), which are auxiliary signals (knee angle, torque, force), convert units to
volts / degrees of flexion / N·m / N, and build the :class:`~synergysim.recording.Recording`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synergysim.errors import InputError, check_option
from synergysim.recording import AuxSignal, Recording, _normalise_label, canonical_muscle_name

#: Names of the auxiliary signals a Recording may carry, with their units (see recording.py).
AUX_UNITS: dict[str, str] = {"knee_angle": "deg", "torque": "N·m", "force": "N"}

# What files call the auxiliary signals (normalised like muscle labels: lower case, no punctuation).
_AUX_ALIASES: dict[str, tuple[str, ...]] = {
    "knee_angle": (
        "knee angle", "k angle", "kangle", "angle", "knee", "knee flexion", "knee flexion angle",
        "flexion angle", "flexo extension", "flexoextension", "fx", "goniometer", "gonio",
        "knee goniometer", "knee angle deg", "kneeangle", "knee angle r", "knee angle l",
    ),
    "torque": (
        "torque", "k torque", "ktorque", "knee torque", "moment", "knee moment", "tq", "knee torque nm",
        "torque nm", "dynamometer torque",
    ),
    "force": ("force", "load cell", "loadcell", "knee force", "force n", "fz"),
}
_AUX_LOOKUP = {_normalise_label(a): name for name, aliases in _AUX_ALIASES.items() for a in aliases}

# Mapping values that mean "leave this channel out".
_DROP_WORDS = {"", "-", "drop", "ignore", "none", "skip"}

#: Voltage units to volts.
_VOLTS_PER_UNIT = {
    "v": 1.0, "volt": 1.0, "volts": 1.0,
    "mv": 1e-3, "millivolt": 1e-3, "millivolts": 1e-3,
    "uv": 1e-6, "µv": 1e-6, "μv": 1e-6, "microvolt": 1e-6, "microvolts": 1e-6,
    "nv": 1e-9,
}
_DEGREES_PER_UNIT = {"deg": 1.0, "degs": 1.0, "degree": 1.0, "degrees": 1.0, "°": 1.0, "rad": 180.0 / math.pi,
                     "radian": 180.0 / math.pi, "radians": 180.0 / math.pi}
_NM_PER_UNIT = {"n·m": 1.0, "n.m": 1.0, "nm": 1.0, "n*m": 1.0, "n m": 1.0, "n-m": 1.0, "newton metre": 1.0,
                "newton meter": 1.0, "n·mm": 1e-3, "n.mm": 1e-3, "nmm": 1e-3, "kn·m": 1e3, "knm": 1e3}
_N_PER_UNIT = {"n": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3, "kgf": 9.80665, "lbf": 4.4482216152605}

UNKNOWN_CHANNEL_CHOICES = ("error", "keep", "ignore")
ANGLE_CONVENTIONS = ("flexion", "internal", "extension")


def _unit_key(unit) -> str:
    return str(unit or "").strip().replace("\u00b5", "u").replace("\u03bc", "u").lower()


def volts_per_unit(unit, *, source, channel: str) -> float:
    """Volts per file unit for an EMG channel (``V``, ``mV``, ``uV``/``µV``, ``nV``)."""
    key = _unit_key(unit)
    if key in _VOLTS_PER_UNIT:
        return _VOLTS_PER_UNIT[key]
    if key in ("", "dimensionless", "none"):
        raise InputError(source, f"EMG channel {channel!r} does not say its unit; give unit='V', 'mV' or 'uV'")
    raise InputError(source, f"EMG channel {channel!r} has unit {unit!r}, not a voltage (V, mV, uV)")


def is_voltage_unit(unit) -> bool:
    return _unit_key(unit) in _VOLTS_PER_UNIT


def volts_per_unit_option(unit) -> float:
    """Volts per unit for the ``unit`` option (``V``, ``mV``, ``uV``); InputError naming the option."""
    key = _unit_key(unit)
    if key not in _VOLTS_PER_UNIT:
        raise InputError("unit", f"allowed EMG units are 'V', 'mV', 'uV', 'nV', but got {unit!r} instead")
    return _VOLTS_PER_UNIT[key]


def check_file(path) -> Path:
    """The path as a Path, or InputError if it is missing, a folder, or empty."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    if path.is_dir():
        raise InputError(path, "is a folder, not a recording file (use read_study for a study folder)")
    if path.stat().st_size == 0:
        raise InputError(path, "the file is empty")
    try:
        with open(path, "rb") as handle:
            handle.read(1)
    except OSError as error:
        raise InputError(path, f"cannot be opened: {error.strerror or error}") from None
    return path


def aux_signal_name(label: str) -> str | None:
    """``knee_angle``, ``torque`` or ``force`` for a label such as ``k_angle`` or ``Flexo-Extension``."""
    key = _normalise_label(label)
    if key in AUX_UNITS:
        return key
    return _AUX_LOOKUP.get(key) or _AUX_LOOKUP.get(key.replace(" ", ""))


@dataclass(frozen=True)
class ChannelRole:
    """What one channel of a file is: ``kind`` is ``emg``, ``aux``, ``drop`` or ``unknown`` (kept)."""

    index: int
    label: str
    kind: str
    name: str


def _mapped_value(mapping, index: int, label: str, channel_id):
    if not mapping:
        return False, None
    # a file with its own channel ids (Spike2): a string key is a label or an id, an int an index
    if channel_id is not None:
        keys = (label, label.strip(), channel_id, index)
    else:
        keys = (label, label.strip(), index, str(index))
    for key in keys:
        if key is not None and key in mapping:
            return True, mapping[key]
    return False, None


def check_mapping(mapping, labels, *, source, ids=None) -> None:
    """InputError if a mapping key names no channel of the file."""
    if not mapping:
        return
    known = set(labels) | {s.strip() for s in labels} | set(range(len(labels)))
    known |= set(ids) if ids is not None else {str(i) for i in range(len(labels))}
    for key in mapping:
        if key not in known:
            raise InputError(source, f"mapping names channel {key!r}, which is not in the file (channels: "
                             f"{', '.join(labels)})")


def resolve_channels(labels, *, source, mapping=None, unknown_channels="error", ids=None) -> list[ChannelRole]:
    """Decide what each channel is.

    Parameters
    ----------
    labels : sequence of str
        Channel labels as the file gives them.
    mapping : dict, optional
        ``{channel label, channel id or 0-based index: muscle, aux name, or "-" to drop}``. With
        ``ids``, a string key is a label or an id and an int key an index; without, a digit
        string is an index too. A muscle alias becomes canonical; a name that is neither a known
        muscle nor an aux name is taken as a muscle under that name (the user said so).
    unknown_channels : {"error", "keep", "ignore"}
        What to do with a channel that is neither a known muscle nor an aux signal nor mapped.
    ids : sequence, optional
        The file's own channel ids (e.g. Spike2 channel numbers), also usable as mapping keys.
    """
    check_option("unknown_channels", unknown_channels, UNKNOWN_CHANNEL_CHOICES)
    if mapping is not None and not isinstance(mapping, dict):
        raise InputError("mapping", f"expected a dict of channel -> muscle, got {type(mapping).__name__}")
    check_mapping(mapping, list(labels), source=source, ids=ids)
    roles = []
    for index, label in enumerate(labels):
        channel_id = None if ids is None else ids[index]
        found, target = _mapped_value(mapping, index, label, channel_id)
        if found:
            text = "" if target is None else str(target).strip()
            if text.lower() in _DROP_WORDS:
                roles.append(ChannelRole(index, label, "drop", ""))
            elif aux_signal_name(text) in AUX_UNITS and canonical_muscle_name(text) is None:
                roles.append(ChannelRole(index, label, "aux", aux_signal_name(text)))
            else:
                roles.append(ChannelRole(index, label, "emg", canonical_muscle_name(text) or text))
            continue
        muscle = canonical_muscle_name(label)
        if muscle is not None:
            roles.append(ChannelRole(index, label, "emg", muscle))
            continue
        aux = aux_signal_name(label)
        if aux is not None:
            roles.append(ChannelRole(index, label, "aux", aux))
            continue
        if unknown_channels == "ignore":
            roles.append(ChannelRole(index, label, "drop", ""))
        elif unknown_channels == "keep":
            roles.append(ChannelRole(index, label, "unknown", label.strip() or f"channel {index}"))
        else:
            raise InputError(
                source,
                f"channel {label!r} is not a known muscle or signal name; say what it is with a mapping "
                f"(mapping={{{label!r}: 'RF'}}, or --map \"{label}=RF\"), or keep it under its own name "
                "with unknown_channels='keep' (--keep-unknown)",
            )
    muscles = [r.name for r in roles if r.kind == "emg"]
    repeated = sorted({m for m in muscles if muscles.count(m) > 1})
    if repeated:
        labels_of = {m: [r.label for r in roles if r.kind == "emg" and r.name == m] for m in repeated}
        raise InputError(source, "several channels are the same muscle: " + "; ".join(
            f"{m} <- {', '.join(map(repr, ls))}" for m, ls in labels_of.items()))
    return roles


def aux_to_convention(name: str, data, unit, *, source, label: str, notes: dict, scale=None,
                      knee_angle_convention: str = "flexion") -> tuple[np.ndarray, str]:
    """Data of one auxiliary signal converted to the project's unit and convention.

    Returns ``(data, unit)``. ``knee_angle`` -> degrees of flexion (0 = straight, positive =
    flexed; ``knee_angle_convention="internal"`` means the file gives the internal angle, 180 =
    straight; ``"extension"`` means flexion is negative in the file). ``torque`` -> N·m,
    ``force`` -> N. ``scale`` (SI units per file unit) overrides the file's unit. When the file's
    unit cannot be converted and no ``scale`` is given, the values are kept as they are and
    ``notes[name]`` says so (``metadata['assumed_units']``).
    """
    data = np.asarray(data, dtype=float)
    target = AUX_UNITS[name]
    table = {"knee_angle": _DEGREES_PER_UNIT, "torque": _NM_PER_UNIT, "force": _N_PER_UNIT}[name]
    key = _unit_key(unit)
    if scale is not None:
        factor = float(scale)
        notes[name] = f"file unit {unit!r} calibrated with a scale of {factor:g} {target} per unit (user option)"
    elif key in table:
        factor = table[key]
    else:
        factor = 1.0
        said = "no unit" if key in ("", "dimensionless") else f"unit {unit!r}"
        remedy = {"torque": "torque_nm_per_unit= (--torque-scale)", "force": "force_n_per_unit=",
                  "knee_angle": "a mapping to drop it, or convert the file"}[name]
        notes[name] = f"channel {label!r} gives {said}; values taken as {target} unscaled (calibrate with {remedy})"
    data = data * factor
    if name == "knee_angle":
        check_option("knee_angle_convention", knee_angle_convention, ANGLE_CONVENTIONS)
        if knee_angle_convention == "internal":
            data = 180.0 - data
        elif knee_angle_convention == "extension":
            data = -data
    return data, target


def make_aux(name, data, rate_hz, unit) -> AuxSignal:
    return AuxSignal(name=name, data=np.asarray(data, dtype=float), rate_hz=float(rate_hz), unit=unit)


def convert_channels(roles, emg_roles, channel, *, source, unit=None, torque_nm_per_unit=None,
                     force_n_per_unit=None, knee_angle_convention="flexion", length=None):
    """The EMG rows in volts and the aux signals of a file's resolved channels.

    Parameters
    ----------
    roles : list of ChannelRole
        Every channel (:func:`resolve_channels`).
    emg_roles : list of ChannelRole
        The channels that are EMG (muscles, and unknown voltage channels the reader keeps as EMG).
    channel : callable
        ``channel(index) -> (label, data, rate_hz, unit in the file)`` for a channel index.
    unit : str, optional
        EMG unit overriding the file's (the ``unit`` option).
    torque_nm_per_unit, force_n_per_unit : float, optional
        Calibrations of the torque / force channels (N·m or N per file unit).
    knee_angle_convention : str, default="flexion"
        See :func:`aux_to_convention`.
    length : int, optional
        Samples kept of each EMG row (the shortest EMG channel).

    Returns
    -------
    rows (list of 1-D arrays, volts), aux (dict name -> AuxSignal in degrees of flexion / N·m / N;
    unknown channels kept as they are), notes (dict of assumed units, for ``metadata['assumed_units']``).
    """
    rows = []
    for role in emg_roles:
        label, data, _, file_unit = channel(role.index)
        scale = volts_per_unit_option(unit) if unit is not None else volts_per_unit(file_unit, source=source,
                                                                                     channel=label)
        rows.append(np.asarray(data if length is None else data[:length], dtype=float) * scale)
    aux, notes = {}, {}
    calibration = {"torque": torque_nm_per_unit, "force": force_n_per_unit}
    for role in roles:
        if role.kind == "aux":
            label, data, rate, file_unit = channel(role.index)
            converted, aux_unit = aux_to_convention(role.name, data, file_unit, source=source, label=label,
                                                    notes=notes, scale=calibration.get(role.name),
                                                    knee_angle_convention=knee_angle_convention)
            if role.name in aux:
                raise InputError(source, f"two channels are {role.name}; drop one with a mapping")
            aux[role.name] = make_aux(role.name, converted, rate, aux_unit)
        elif role.kind == "unknown" and role not in emg_roles:
            label, data, rate, file_unit = channel(role.index)
            aux[role.name] = make_aux(role.name, data, rate, file_unit)
    return rows, aux, notes


def finish_recording(*, emg, rate_hz, muscles, source, fmt, aux=None, events=None, metadata=None,
                     required_muscles=None, subject=None, knee_angle_deg=None, position=None) -> Recording:
    """Build the Recording (which checks shape, rate >= 900 Hz, finiteness) and required muscles."""
    if len(muscles) == 0:
        raise InputError(source, "no EMG channel found (no channel is a known muscle name; give a mapping)")
    recording = Recording(
        emg=emg, rate_hz=rate_hz, muscles=tuple(muscles), aux=dict(aux or {}),
        events=sorted(events or [], key=lambda e: e.time_s), subject=subject,
        knee_angle_deg=knee_angle_deg, position=position, source=Path(source), format=fmt,
        metadata=dict(metadata or {}),
    )
    if required_muscles:
        if isinstance(required_muscles, str):
            required_muscles = [m for m in re.split(r"[,\s]+", required_muscles) if m]
        wanted = [canonical_muscle_name(m) or m for m in required_muscles]
        recording.require_muscles(wanted)
    return recording


def condition_from_file_name(path) -> dict:
    """Subject (``p3``) and knee angle (``_60deg``) written in a Leeds-style file name, if any."""
    stem = Path(path).stem
    found = {}
    angle = re.search(r"_(-?\d+(?:\.\d+)?)\s*deg", stem, flags=re.IGNORECASE)
    if angle:
        found["knee_angle_deg"] = float(angle.group(1))
    subject = re.match(r"(p\d+)(?:_|$)", stem, flags=re.IGNORECASE)
    if subject:
        found["subject"] = subject.group(1).lower()
    return found


def split_unit_suffix(label: str) -> tuple[str, str | None]:
    """``"RF (mV)"`` -> ``("RF", "mV")``; ``"Times"`` -> ``("Times", None)``."""
    match = re.match(r"^(.*?)\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$", label)
    if match:
        return match.group(1).strip(), match.group(2)
    return label.strip(), None
