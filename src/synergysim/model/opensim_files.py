"""OpenSim files out: a trial's muscle controls as a ``.sto`` and its posture as a ``.mot``.

A torque evaluation (knee held at one angle, muscles at constant activations) becomes two files
that OpenSim reads without synergysim:

- :func:`write_controls_sto` -- the controls storage (columns ``time`` and the model's own muscle
  names, ``inDegrees=no``), which OpenSim's Forward tool and ``PrescribedController`` take as the
  controls file;
- :func:`write_coordinates_mot` -- a motion file (columns ``time`` and coordinate names,
  ``inDegrees=yes`` as the GUI and the tools expect), which the GUI loads onto the model;
- :func:`write_trial_files` -- both, for a :class:`~synergysim.model.KneeModel` at a knee angle.

Both hold the text OpenSim's own ``Storage`` prints (header: name, ``version=1``, ``nRows``,
``nColumns``, ``inDegrees``, ``endheader``; the column labels; each value as C's ``%16.8lf``, the
width and the 8 decimals of OpenSim's default output precision), byte for byte
(:func:`storage_text`; tests/model holds it to ``Storage.printToFile``), formatted here rather than
printed by OpenSim through a scratch file, and written atomically (:mod:`synergysim._atomic`), so a
failed or interrupted write never leaves a half-written file. Values are constant in time: two
rows, ``t = 0`` and ``t = duration_s``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

from synergysim._atomic import atomic_write_bytes
from synergysim.errors import InputError
from synergysim.model.knee_model import ANKLE_COORDINATE_CANDIDATES, HIP_COORDINATE_CANDIDATES

__all__ = ["storage_text", "trial_file_bytes", "write_controls_sto", "write_coordinates_mot", "write_trial_files"]

#: Decimals written (OpenSim's own default output precision, ``IO::GetPrecision``).
PRECISION = 8
#: The width of a value: OpenSim's double format is ``%<PRECISION + 8>.<PRECISION>lf``.
WIDTH = PRECISION + 8


def _check_duration(duration_s) -> float:
    try:
        duration = float(duration_s)
    except (TypeError, ValueError):
        raise InputError("duration_s", f"must be a number of seconds, got {duration_s!r}") from None
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError("duration_s", f"must be a positive number of seconds, got {duration:g}")
    return duration


def _check_label(label, source: str, what: str) -> str:
    """A column label OpenSim's readers split correctly: a non-empty name without white space."""
    if not isinstance(label, str) or not label or label != "".join(label.split()) or label in ("time", "t"):
        raise InputError(source, f"{what} name {label!r} cannot be a column of an OpenSim storage file "
                                 "(it must be a non-empty name without spaces, not 'time')")
    return label


def _check_number(value, source: str, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(source, f"{what} is not a number: {value!r}") from None
    if not math.isfinite(number):
        raise InputError(source, f"{what} is {number:g}, not a finite number")
    return number


def storage_text(name: str, columns: Mapping[str, float], *, duration_s: float, in_degrees: bool) -> str:
    """The text ``opensim.Storage`` prints (``printToFile`` at OpenSim's default precision, 8) for
    constant ``columns`` (label -> value, already checked: :func:`_columns`) at t = 0 and t =
    ``duration_s``: the header, the labels (``time`` first) tab-separated, then each row's time and
    values as C's ``%16.8lf`` (Python's ``%`` formatting is the same: the correctly rounded decimal
    of the double, ``-0.00000000`` for a negative value that rounds to zero), tab-separated."""
    values = "".join("\t%*.*f" % (WIDTH, PRECISION, value) for value in columns.values())
    rows = "".join("%*.*f%s\n" % (WIDTH, PRECISION, time, values) for time in (0.0, float(duration_s)))
    return (f"{name}\nversion=1\nnRows=2\nnColumns={len(columns) + 1}\ninDegrees={'yes' if in_degrees else 'no'}\n"
            "endheader\ntime\t" + "\t".join(columns) + "\n" + rows)


def _controls_text(model_activations, duration_s) -> str:
    columns = _columns(model_activations, "model_activations", "muscle", "activation in [0, 1]", "activation of")
    for muscle, number in columns.items():
        if not 0.0 <= number <= 1.0:
            raise InputError("model_activations", f"activation of {muscle} is {number:g}, outside [0, 1]")
    return storage_text("Controls", columns, duration_s=_check_duration(duration_s), in_degrees=False)


def _coordinates_text(coordinates_deg, duration_s) -> str:
    columns = _columns(coordinates_deg, "coordinates_deg", "coordinate", "value in degrees", "value of coordinate")
    return storage_text("Coordinates", columns, duration_s=_check_duration(duration_s), in_degrees=True)


def write_controls_sto(path, model_activations: Mapping[str, float], *, duration_s: float = 1.0,
                       durable: bool = True) -> Path:
    """Write constant muscle controls as an OpenSim controls storage (``.sto``).

    Parameters
    ----------
    path : path-like
        The file to write (its folder is created if needed); replaced atomically.
    model_activations : mapping
        The model's own muscle name (e.g. ``"rect_fem_r"``) -> activation in [0, 1]; one column
        each, in the mapping's order. (Thelen2003 muscles clamp activation below at 0.01.)
    duration_s : float, default=1.0
        Time of the last row, seconds; the controls are constant from ``t = 0`` to it.
    durable : bool, default=True
        fsync the file before it replaces ``path`` (:func:`synergysim._atomic.atomic_open`).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        An activation that is not a finite number in [0, 1] (naming the muscle), a name that cannot
        be a column (empty, with spaces, ``time``), no muscles at all, or a bad ``duration_s``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "controls.sto"
    >>> _ = write_controls_sto(target, {"rect_fem_r": 1.0, "vas_lat_r": 0.25})
    >>> print(target.read_text().split("endheader")[0].strip())
    Controls
    version=1
    nRows=2
    nColumns=3
    inDegrees=no
    """
    return atomic_write_bytes(path, _controls_text(model_activations, duration_s).encode("utf-8"), durable=durable)


def write_coordinates_mot(path, coordinates_deg: Mapping[str, float], *, duration_s: float = 1.0,
                          durable: bool = True) -> Path:
    """Write constant coordinate values as an OpenSim motion file (``.mot``, ``inDegrees=yes``).

    Parameters
    ----------
    path : path-like
        The file to write (its folder is created if needed); replaced atomically.
    coordinates_deg : mapping
        The model's coordinate name (e.g. ``"knee_angle_r"``) -> value in degrees, in the
        coordinate's own sign (gait2392's ``knee_angle_r`` is negative in flexion). OpenSim
        converts rotational coordinates to radians on reading (``inDegrees=yes``).
    duration_s : float, default=1.0
        Time of the last row, seconds.
    durable : bool, default=True
        fsync the file before it replaces ``path``.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        A value that is not a finite number (naming the coordinate), a bad name, no coordinates, or
        a bad ``duration_s``.
    """
    return atomic_write_bytes(path, _coordinates_text(coordinates_deg, duration_s).encode("utf-8"), durable=durable)


def _columns(values, source: str, what: str, meaning: str, called: str) -> dict[str, float]:
    """``values`` (name -> number) checked as the columns of a storage file: a non-empty mapping
    of valid names to finite numbers; errors name ``source`` and the entry."""
    if not isinstance(values, Mapping):
        raise InputError(source, f"must be a mapping {what} -> {meaning}")
    if not values:
        raise InputError(source, f"no {what}s to write")
    columns = {}
    for name, value in values.items():
        _check_label(name, source, what)
        columns[name] = _check_number(value, source, f"{called} {name}")
    return columns


def write_trial_files(model, angle_deg: float, model_activations: Mapping[str, float], folder, stem: str, *,
                      duration_s: float = 1.0, durable: bool = True) -> dict[str, Path]:
    """Write one torque evaluation as ``<stem>_controls.sto`` and ``<stem>_coordinates.mot``.

    Parameters
    ----------
    model : KneeModel
    angle_deg : float
        Knee flexion, degrees (0 = straight); must lie in ``model.angle_range_deg``.
    model_activations : mapping
        The model's own muscle name -> activation in [0, 1], as
        ``model.model_activations(channel_activations)`` gives. Every muscle of the OpenSim model
        (``model.model_muscles``, in model order) gets a column; those missing from the mapping get 0.
    folder : path-like
        Where to write (created if needed).
    stem : str
        File name stem (no folders).
    duration_s : float, default=1.0
        Time of the last row of both files, seconds.
    durable : bool, default=True
        fsync each file before it replaces the old one (:func:`synergysim._atomic.atomic_open`).
        A study run writes its trials' files without (``False``): they are copies of the bytes its
        unit cache holds, and every later run into the folder compares each file with them and
        rewrites one that differs.

    Returns
    -------
    dict
        ``{"controls": Path, "motion": Path}``. The motion file holds the knee coordinate (degrees,
        the model's sign: ``model.coordinate_value(angle_deg)`` in degrees) and the held hip flexion
        and ankle coordinates when the model has them.

    Raises
    ------
    InputError
        An angle outside the model's range, a muscle name the model does not have, an activation
        outside [0, 1] (naming the muscle), or a stem that is not a plain file name.
    """
    if not isinstance(stem, str) or not stem or Path(stem).name != stem or stem in (".", ".."):
        raise InputError("stem", f"must be a plain file name without folders, got {stem!r}")
    files = trial_file_bytes(model, angle_deg, model_activations, duration_s=duration_s)
    folder = Path(folder)
    return {"controls": atomic_write_bytes(folder / f"{stem}_controls.sto", files["controls.sto"], durable=durable),
            "motion": atomic_write_bytes(folder / f"{stem}_coordinates.mot", files["coordinates.mot"], durable=durable)}


def trial_file_bytes(model, angle_deg: float, model_activations: Mapping[str, float], *,
                     duration_s: float = 1.0) -> dict[str, bytes]:
    """The two files of :func:`write_trial_files` as bytes, by the ending of their names:
    ``{"controls.sto": ..., "coordinates.mot": ...}`` (the same arguments and errors, no file written)."""
    angle = model.check_angle(angle_deg)
    if not isinstance(model_activations, Mapping):
        raise InputError("model_activations", "must be a mapping model muscle -> activation in [0, 1]")
    model_muscles = list(model.model_muscles)
    unknown = [name for name in model_activations if name not in model_muscles]
    if unknown:
        raise InputError("model_activations", f"{unknown[0]!r} is not a muscle of the model "
                                              f"(its muscles: {', '.join(model_muscles)})")
    controls = {name: model_activations.get(name, 0.0) for name in model_muscles}

    coordinate_set = model.osim_model.getCoordinateSet()
    names = {coordinate_set.get(i).getName() for i in range(coordinate_set.getSize())}
    coordinates = {model.knee_coordinate: math.degrees(model.coordinate_value(angle))}
    hip = next((c for c in HIP_COORDINATE_CANDIDATES if c in names), None)
    ankle = next((c for c in ANKLE_COORDINATE_CANDIDATES if c in names), None)
    if hip is not None and hip != model.knee_coordinate:
        coordinates[hip] = model.hip_flexion_deg
    if ankle is not None and ankle != model.knee_coordinate:
        coordinates[ankle] = model.ankle_deg
    return {"controls.sto": _controls_text(controls, duration_s).encode("utf-8"),
            "coordinates.mot": _coordinates_text(coordinates, duration_s).encode("utf-8")}
