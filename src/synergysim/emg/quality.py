"""Channel quality flags: flat (no signal) and clipped (amplifier or ADC saturation) channels.

A flagged channel is reported in the output, never silently used: a *flat* channel's activations
are NaN; a *clipped* channel's are kept (they under-estimate the activation) with the flag beside.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: A channel whose standard deviation is below this is flat (volts; surface-EMG noise floors are
#: about 1-5 µV RMS, Merletti & Parker 2004, ch. 5).
FLAT_STD_V = 1e-7
#: ... or below this fraction of the median standard deviation of the recording's channels.
FLAT_RELATIVE = 1e-3
#: A channel with at least this fraction of its samples at its extreme values is clipped.
CLIP_FRACTION = 0.002


def channel_quality(emg: np.ndarray, muscles, *, flat_std_v: float = FLAT_STD_V,
                    flat_relative: float = FLAT_RELATIVE, clip_fraction: float = CLIP_FRACTION,
                    clip_tolerance: float = 1e-3) -> pd.DataFrame:
    """Flag flat and clipped channels.

    Parameters
    ----------
    emg : ndarray, shape (n_channels, n_samples)
        EMG in volts.
    muscles : sequence of str
        Channel names.
    flat_std_v : float, default=1e-7
        Absolute flatness limit on the standard deviation, volts.
    flat_relative : float, default=1e-3
        Relative flatness limit (fraction of the median channel standard deviation).
    clip_fraction : float, default=0.002
        Fraction of samples within ``clip_tolerance`` (of the channel's range) of its minimum or
        maximum above which it is clipped (a clean signal touches its extremes a few times only).

    Returns
    -------
    DataFrame with columns muscle, std_v, clipped_fraction, flat, clipped, flag ("ok", "flat",
    "clipped").
    """
    emg = np.atleast_2d(np.asarray(emg, dtype=float))
    std = emg.std(axis=1)
    median_std = float(np.median(std)) if len(std) else 0.0
    rows = []
    for muscle, channel, s in zip(muscles, emg, std):
        flat = bool(s < flat_std_v or (len(std) > 1 and s < flat_relative * median_std))
        lo, hi = channel.min(), channel.max()
        tol = clip_tolerance * (hi - lo)
        at_rail = np.mean((channel >= hi - tol) | (channel <= lo + tol)) if hi > lo else 1.0
        clipped = bool(not flat and at_rail >= clip_fraction)
        rows.append({"muscle": muscle, "std_v": float(s), "clipped_fraction": float(at_rail), "flat": flat,
                     "clipped": clipped, "flag": "flat" if flat else "clipped" if clipped else "ok"})
    return pd.DataFrame(rows, columns=["muscle", "std_v", "clipped_fraction", "flat", "clipped", "flag"])


def recording_quality(recording, **params) -> pd.DataFrame:
    """:func:`channel_quality` of a Recording's EMG."""
    return channel_quality(recording.emg, recording.muscles, **params)
