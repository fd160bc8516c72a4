"""Per-trial features: one number per muscle and trial, proportional to its activation.

- :func:`frequency_weighted_amplitude` (the paper, Sec. 4.1.3): F = sum over f from ``low_hz`` to
  the cut-off of f * |V(f)|, "a weighted sum where each constituent frequency component is
  multiplied by its amplitude" (MUAP size principle: stronger contractions recruit larger units).
  |V(f)| is the amplitude spectral density (V/√Hz, see
  :func:`synergysim.emg.spectrum.amplitude_spectrum`) and the sum is multiplied by the bin width,
  so trials of different lengths are comparable; for trials of one length this is the paper's sum
  times a constant.
- :func:`window_rms` (the standard pipeline): RMS of a signal over a window centred on the trial.
"""

from __future__ import annotations

import numpy as np

from synergysim.emg.spectrum import amplitude_spectrum
from synergysim.errors import InputError


def frequency_weighted_amplitude(segment: np.ndarray, rate_hz: float, *, cutoff_hz: float,
                                 low_hz: float = 20.0) -> np.ndarray:
    """The paper's feature F = Σ_{low ≤ f ≤ cutoff} f·|V(f)|·Δf for a segment (or each row).

    Parameters
    ----------
    segment : ndarray, shape (n_samples,) or (n_channels, n_samples)
        EMG in volts.
    rate_hz : float
        Sampling rate, Hz.
    cutoff_hz : float
        Highest frequency summed (the cut-off of :func:`~synergysim.emg.spectrum.cutoff_frequency`).
    low_hz : float, default=20
        Lowest frequency summed (the sensors' high-pass, Sec. 3.1.2 of the paper).

    Returns
    -------
    float or ndarray (n_channels,), in V·Hz^1.5 (an arbitrary but common unit; normalise it).
    """
    if not cutoff_hz > low_hz:
        raise InputError("cutoff_hz", f"cut-off {cutoff_hz} Hz must be above the low edge {low_hz} Hz")
    freqs, amplitude = amplitude_spectrum(segment, rate_hz)
    keep = (freqs >= low_hz) & (freqs <= cutoff_hz)
    df = rate_hz / np.asarray(segment).shape[-1]
    return np.sum(freqs[keep] * amplitude[..., keep], axis=-1) * df


def frequency_weighted_curve(segment: np.ndarray, rate_hz: float, *, low_hz: float = 20.0,
                             resolution_hz: float = 1.0, spectrum=None):
    """:func:`frequency_weighted_amplitude` at every cut-off of the grid 0, 1, 2 ... Hz up to the
    Nyquist frequency (the grid the study's cut-off is chosen on, :func:`~synergysim.emg.spectrum.spectrum_sum`).

    What a recording keeps of a trial so that the feature can be taken once the study-wide
    cut-off is known, without the signal. Returns ``(cutoffs_hz, F)`` with F of shape
    (n_channels, n_cutoffs) (or (n_cutoffs,) for one segment); F is 0 below ``low_hz``. A running
    sum, so it equals the direct sum up to rounding (``tests/emg/test_streamed_activations.py``).

    ``spectrum``: the segment's ``amplitude_spectrum(segment, rate_hz)`` when the caller has it
    (it is then not computed again); InputError if its shape does not fit the segment's.
    """
    segment = np.asarray(segment, dtype=float)
    if spectrum is None:
        freqs, amplitude = amplitude_spectrum(segment, rate_hz)
    else:
        freqs, amplitude = spectrum
        if np.shape(amplitude) != segment.shape[:-1] + (segment.shape[-1] // 2 + 1,) or np.shape(freqs) != np.shape(amplitude)[-1:]:
            raise InputError("spectrum", f"a spectrum of shape {np.shape(amplitude)} is not that of a segment of shape "
                             f"{segment.shape}")
    weighted = np.where(freqs >= low_hz, freqs, 0.0) * amplitude
    running = np.cumsum(weighted, axis=-1) * (rate_hz / segment.shape[-1])
    cutoffs = np.arange(0.0, float(rate_hz) / 2 + resolution_hz / 2, resolution_hz)
    last = np.searchsorted(freqs, cutoffs, side="right") - 1  # the last bin at or below each cut-off
    return cutoffs, np.where(cutoffs >= low_hz, running[..., last], 0.0)


def window_rms(signal: np.ndarray, rate_hz: float, *, start_s: float, end_s: float,
               window_s: float | None = 1.0) -> np.ndarray:
    """RMS of ``signal`` (1-D or channels x samples) over the central ``window_s`` of [start, end].

    ``window_s=None`` (or a window longer than the span) uses the whole span. Units of ``signal``.
    """
    signal = np.asarray(signal, dtype=float)
    centre = (start_s + end_s) / 2
    if window_s is not None and window_s < end_s - start_s:
        start_s, end_s = centre - window_s / 2, centre + window_s / 2
    first = max(0, int(round(start_s * rate_hz)))
    last = min(signal.shape[-1], int(round(end_s * rate_hz)))
    if last - first < 2:
        raise InputError("trial", f"the window {start_s:g}-{end_s:g} s holds no samples")
    part = signal[..., first:last]
    return np.sqrt(np.mean(part**2, axis=-1))


def moving_rms(signal: np.ndarray, rate_hz: float, *, window_s: float = 1.0) -> np.ndarray:
    """Moving RMS over ``window_s`` seconds (centred) of a signal sampled at ``rate_hz`` (Hz); same
    shape and units as ``signal`` (volts for EMG)."""
    from scipy.ndimage import uniform_filter1d

    width = max(1, int(round(window_s * rate_hz)))
    return np.sqrt(np.maximum(uniform_filter1d(np.asarray(signal, float) ** 2, width, axis=-1, mode="nearest"), 0))
