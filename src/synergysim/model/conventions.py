"""The one place angles and activations are validated.

Joint angle: degrees in the task's convention (:mod:`synergysim.task`; the knee: flexion, 0 =
straight leg, positive = flexed), inside the model's range. Activations: finite numbers in [0, 1],
keyed by the task's channels (the knee's RF VL VM ST BF MG TA by default, their aliases, or a
model muscle's own name used as a channel), or arrays whose last axis holds the channels in the
task's order. Values outside
[0, 1] are rejected, never clipped: where a feature may exceed 1 (the paper's RF-relative
feature) the EMG step decides, once, and records it.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES, canonical_muscle_name


def check_number(value, *, name: str, low: float, high: float, unit: str = "deg") -> float:
    """``value`` as a float in [low, high], or :class:`InputError` naming ``name``.

    >>> check_number("60", name="--angle", low=0, high=120)
    60.0
    >>> check_number(130, name="--angle", low=0, high=120)
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: --angle: 130 deg is outside 0 to 120 deg
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(name, f"expected a number of {unit}, got {value!r}") from None
    if not (math.isfinite(number) and low - 1e-9 <= number <= high + 1e-9):
        raise InputError(name, f"{number:g} {unit} is outside {low:g} to {high:g} {unit}")
    return number


def check_angles(angle_deg, angle_range_deg, *, name: str = "angle_deg", joint: str = "knee",
                 positive: str = "flexion"):
    """A joint angle (float) or array of angles (ndarray) inside ``angle_range_deg`` (degrees, in
    the task's convention: ``positive`` names what a positive angle is)."""
    low, high = angle_range_deg
    what = f"{joint} {positive} angle" if positive != "coordinate" else f"{joint} angle"
    if np.ndim(angle_deg) == 0:
        try:
            angle = float(angle_deg)
        except (TypeError, ValueError):
            raise InputError(name, f"{joint} angle must be a number of degrees, got {angle_deg!r}") from None
        if not (math.isfinite(angle) and low - 1e-9 <= angle <= high + 1e-9):
            raise InputError(name, f"{what} {angle:g} deg is outside the model's range "
                                   f"{low:g} to {high:g} deg")
        return angle
    angles = np.asarray(angle_deg, dtype=float)
    if angles.size and (not np.all(np.isfinite(angles)) or angles.min() < low - 1e-9 or angles.max() > high + 1e-9):
        raise InputError(name, f"{what} outside the model's range {low:g} to {high:g} deg")
    return angles


def channel_name(label, channels) -> str | None:
    """The channel of ``channels`` a label names: a surface-EMG name or alias (``rect_fem`` ->
    ``RF``) or a channel's own name (a model muscle used as a channel, ``TRIlong``); None if none."""
    text = str(label)
    if text in channels:
        return text
    channel = canonical_muscle_name(text)
    return channel if channel in channels else None


def check_channel_activations(activations: Mapping | None, *, name: str = "activations",
                              channels=CANONICAL_MUSCLES) -> tuple[dict, tuple]:
    """Channel activations as ``({channel: value} for every channel, channels given)``.

    ``channels``: the task's channel set (default the knee's seven). Unknown names, a channel
    given twice (``RF`` and ``rect_fem``), non-numbers and values outside [0, 1] raise
    :class:`InputError` naming ``name``.

    >>> values, given = check_channel_activations({"RF": 1, "vas_lat_r": 0.5})
    >>> values["VL"], values["TA"], given
    (0.5, 0.0, ('RF', 'VL'))
    >>> check_channel_activations({"RF": 1.5})
    Traceback (most recent call last):
    ...
    synergysim.errors.InputError: activations: activation of RF is 1.5, outside [0, 1]
    """
    if activations is None:
        activations = {}
    if not isinstance(activations, Mapping):
        raise InputError(name, "activations must be a mapping muscle -> value in [0, 1]")
    values = {m: 0.0 for m in channels}
    given = []
    for label, value in activations.items():
        channel = channel_name(label, channels)
        if channel is None:
            raise InputError(name, f"unknown muscle {label!r} (known: {', '.join(channels)})")
        if channel in given:
            raise InputError(name, f"muscle {channel} is given twice")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise InputError(name, f"activation of {channel} is not a number: {value!r}") from None
        if not (math.isfinite(number) and 0.0 <= number <= 1.0):
            raise InputError(name, f"activation of {channel} is {number:g}, outside [0, 1]")
        values[channel] = number
        given.append(channel)
    return values, tuple(given)


def check_activation_array(activations, *, name: str = "activations", channels=CANONICAL_MUSCLES) -> np.ndarray:
    """An array of activations whose last axis is the channels, all finite and in [0, 1]."""
    act = np.asarray(activations, dtype=float)
    if act.ndim == 0 or act.shape[-1] != len(channels):
        raise InputError(name, f"expected an array whose last axis has the {len(channels)} muscles "
                               f"{', '.join(channels)}, got shape {act.shape}")
    if act.size and (not np.all(np.isfinite(act)) or act.min() < 0.0 or act.max() > 1.0):
        raise InputError(name, "activations must lie in [0, 1]")
    return act
