"""The compact data the report's figures are drawn from, as a run stores it (no pickle).

A run keeps, per recording, what its trial-localisation figure (the paper's Fig. 5) shows and no
more: the EMG as its min/max envelope at screen resolution (:data:`ENVELOPE_RUNS` runs of
samples, two points each, in mV), the activity curve with its threshold, the summed activity
spectrogram in dB (frequencies up to :data:`SPECTROGRAM_MAX_HZ`, in the 256 levels of the figure's
colour map between its lowest and highest value) and each trial's span and
centre: ``OUT/figures/localisation/<recording>.npz`` (:func:`figure_data_npz`), about 150 kB
where the recording is megabytes. The study's averaged spectrum (the paper's Fig. 6) is
``OUT/figures/spectrum.npz``. The other figures are drawn from the run's tables.

The HTML report draws every figure from these in the reader's browser
(:mod:`synergysim.report.charts`); :func:`synergysim.report.figures.write_figures` draws the
same with matplotlib as PNG or SVG files on request.
"""

from __future__ import annotations

import io
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

from synergysim.errors import InputError

__all__ = ["ENVELOPE_RUNS", "SPECTROGRAM_MAX_HZ", "localisation_data", "figure_data_npz", "read_npz", "read_localisation",
           "spectrogram_db",
           "localisation_file_name", "spectrum_data", "envelope"]

#: Runs of samples the EMG envelope keeps per recording (each run's minimum and maximum, two
#: points): two points per pixel column of a 1200-pixel-wide figure, so the drawing looks like
#: every sample drawn, peaks included.
ENVELOPE_RUNS = 1200
#: The spectrogram kept up to this frequency (the figure's axis; surface EMG's power lies below
#: about 500 Hz, Merletti & Parker 2004, ch. 4).
SPECTROGRAM_MAX_HZ = 500.0


def envelope(times: np.ndarray, data: np.ndarray, *, runs: int) -> tuple[np.ndarray, np.ndarray]:
    """``data`` (channels x samples) as its envelope: for each of ``runs`` runs of (nearly) equal
    length, the run's minimum at its first sample time and its maximum at its last. Data with no
    more than ``2 * runs`` samples are returned as they are."""
    n = data.shape[1]
    if n <= 2 * runs:
        return times, data
    starts = np.linspace(0, n, runs + 1).astype(int)[:-1]
    stops = np.append(starts[1:], n) - 1
    pair = np.empty((data.shape[0], runs, 2), dtype=data.dtype)
    pair[..., 0] = np.minimum.reduceat(data, starts, axis=1)
    pair[..., 1] = np.maximum.reduceat(data, starts, axis=1)
    return np.column_stack([times[starts], times[stops]]).ravel(), pair.reshape(data.shape[0], -1)


def localisation_data(recording, localisation, *, runs: int = ENVELOPE_RUNS) -> dict:
    """What one recording's localisation figure shows, as arrays (a dict the unit cache and
    :func:`figure_data_npz` store).

    ``recording`` a :class:`~synergysim.recording.Recording` (EMG in volts), ``localisation`` its
    :class:`~synergysim.emg.trials.Localisation`. Keys: ``muscles`` (str), ``times_s`` and
    ``emg_mv`` (muscles x points: the envelope, :func:`envelope`, in mV), ``curve_times_s``,
    ``curve`` (summed power) and ``threshold``, ``snr_db``, ``frequencies_hz`` and
    ``spectrogram_level`` (frequencies x times, uint8: ``10 log10`` of the summed power in 256
    levels from ``spectrogram_db_range[0]`` to ``[1]``, the resolution of the figure's colour map;
    :func:`spectrogram_db`), ``trial``,
    ``start_s``, ``end_s``, ``centre_s`` (one per trial), ``method`` (``localised_from``).
    """
    times, emg = envelope(recording.times(), np.asarray(recording.emg, float), runs=max(1, runs))
    freqs = np.asarray(localisation.frequencies_hz, float)
    keep = freqs <= SPECTROGRAM_MAX_HZ
    power = np.asarray(localisation.spectrogram, float)[keep]
    trials = list(localisation.trials)
    return {
        "muscles": np.array(list(recording.muscles), dtype=str),
        "times_s": np.asarray(times, float),
        "emg_mv": (emg * 1e3).astype(np.float32),
        "curve_times_s": np.asarray(localisation.times_s, float),
        "curve": np.asarray(localisation.curve, float),
        "threshold": np.float64(localisation.threshold),
        "snr_db": np.float64(localisation.snr_db),
        "frequencies_hz": freqs[keep],
        **_levels(10 * np.log10(power + np.finfo(float).tiny)),
        "trial": np.array([int(t.index) for t in trials], dtype=np.int64),
        "start_s": np.array([t.start_s for t in trials], dtype=float),
        "end_s": np.array([t.end_s for t in trials], dtype=float),
        "centre_s": np.array([t.centre_s for t in trials], dtype=float),
        "method": np.array(str(localisation.method)),
    }


def _levels(decibels: np.ndarray) -> dict:
    finite = decibels[np.isfinite(decibels)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    step = (high - low) / 255 or 1.0
    return {"spectrogram_level": np.clip(np.round((decibels - low) / step), 0, 255).astype(np.uint8),
            "spectrogram_db_range": np.array([low, high])}


def spectrogram_db(data: dict) -> np.ndarray:
    """The spectrogram of :func:`localisation_data` in dB (each level's value: within 1/510 of
    the range of its true value)."""
    low, high = (float(v) for v in data["spectrogram_db_range"])
    return low + np.asarray(data["spectrogram_level"], float) * ((high - low) / 255)


def localisation_file_name(recording: str) -> str:
    """The file name of a recording's figure data (``OUT/figures/localisation/<name>.npz``); its
    PNG or SVG, on request, has the same stem."""
    return recording.replace("/", "__") + ".npz"


#: The figure data this process encoded last (:func:`figure_data_npz`): the ``.npz`` bytes -> the
#: arrays as :func:`read_npz` gives them back, so that the run's report does not parse again a file
#: the run just wrote (a file holding exactly these bytes). The oldest are forgotten beyond
#: :data:`KEPT_BYTES` of files.
_ENCODED: OrderedDict[bytes, dict] = OrderedDict()
KEPT_BYTES = 64 << 20


def figure_data_npz(data: dict) -> bytes:
    """``data`` (:func:`localisation_data`, or any dict of arrays) as ``.npz`` bytes (numeric and
    string arrays only: read back without pickle, :func:`read_npz`). Not compressed: zlib takes
    about 20 times as long (9 ms a recording) for a file a quarter smaller."""
    buffer = io.BytesIO()
    arrays = {key: np.asarray(value) for key, value in data.items()}
    for key, value in arrays.items():
        if value.dtype.kind not in "biufU":
            raise TypeError(f"figure data {key!r}: {value.dtype} cannot be stored without pickle")
    np.savez(buffer, **arrays)
    encoded = buffer.getvalue()
    _ENCODED[encoded] = _as_read({key: value.copy() for key, value in arrays.items()})
    kept = sum(map(len, _ENCODED))
    while kept > KEPT_BYTES and len(_ENCODED) > 1:
        kept -= len(_ENCODED.popitem(last=False)[0])
    return encoded


def _as_read(arrays: dict) -> dict:
    return {key: value.item() if value.ndim == 0 else value for key, value in arrays.items()}


def read_npz(path) -> dict:
    """A figure data file (:func:`figure_data_npz`) as a dict of arrays (0-d arrays as Python
    scalars), read without pickle; :class:`~synergysim.errors.InputError` naming the file when it
    is damaged. A file holding the very bytes this process encoded lately is not parsed again
    (the arrays encoded, copies)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        kept = _ENCODED.get(raw)
        if kept is not None:
            return {key: value.copy() if isinstance(value, np.ndarray) else value for key, value in kept.items()}
        with np.load(io.BytesIO(raw), allow_pickle=False) as members:
            data = {key: members[key] for key in members.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as error:
        raise InputError(path, f"damaged: not a readable figure data file ({type(error).__name__}: {error})") from None
    return _as_read(data)


#: What every localisation data file holds (:func:`localisation_data`).
LOCALISATION_KEYS = ("muscles", "times_s", "emg_mv", "curve_times_s", "curve", "threshold", "snr_db", "frequencies_hz",
                     "spectrogram_level", "spectrogram_db_range", "trial", "start_s", "end_s", "centre_s", "method")


def read_localisation(path) -> dict:
    """A recording's localisation data file (:func:`read_npz`), or an
    :class:`~synergysim.errors.InputError` naming it when it lacks one of :data:`LOCALISATION_KEYS`
    (damaged, or written by another version)."""
    data = read_npz(path)
    missing = [key for key in LOCALISATION_KEYS if key not in data]
    if missing:
        raise InputError(path, f"not a localisation data file of this synergysim (no {', '.join(missing)}); "
                               "run the study again into this folder")
    return data


def spectrum_data(extras: dict) -> dict | None:
    """The study's averaged spectrum and cut-off (the paper's Fig. 6) from a run's ``extras``:
    ``frequencies_hz``, ``amplitude``, ``cutoff_hz`` and, from the paper's cut-off heuristic
    (:class:`~synergysim.emg.spectrum.CutoffResult`), its ``threshold``, ``bin_edges``,
    ``counts`` and ``envelope``; ``None`` when the run has neither spectrum nor cut-off."""
    cutoff = extras.get("cutoff")
    if cutoff is not None:
        return {"frequencies_hz": np.asarray(cutoff.frequencies_hz, float), "amplitude": np.asarray(cutoff.amplitude, float),
                "cutoff_hz": np.float64(cutoff.cutoff_hz), "threshold": np.float64(cutoff.threshold),
                "bin_edges": np.asarray(cutoff.bin_edges, float), "counts": np.asarray(cutoff.counts, float),
                "envelope": np.asarray(cutoff.envelope, float)}
    spectrum, cutoff_hz = extras.get("spectrum"), extras.get("cutoff_hz")
    if spectrum is None and cutoff_hz is None:
        return None
    data = {"cutoff_hz": np.float64(np.nan if cutoff_hz is None else cutoff_hz)}
    if spectrum is not None:
        data.update(frequencies_hz=np.asarray(spectrum["frequencies_hz"], float),
                    amplitude=np.asarray(spectrum["amplitude"], float))
    return data
