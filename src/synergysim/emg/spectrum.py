"""The paper's cut-off frequency heuristic (Feldotto et al. 2022, Sec. 4.1.2 "Signal Preprocessing").

"After averaging the FFT values across all study experiments and creating an amplitude-wise
histogram of the frequencies, we fit a binomial distribution envelope to said histogram. We then find
that the first outlier outside the standard deviation acts as a good amplitude threshold. The highest
frequency reaching this threshold will therefore be considered the cut-off point."

Read here as:

1. :func:`average_spectrum`: the amplitude spectrum |FFT| of every trial segment (each muscle of
   each trial of each recording), put on one frequency grid and averaged.
2. :func:`cutoff_frequency`: a histogram of the averaged amplitudes (one count per frequency bin,
   ``n_bins`` amplitude bins); a binomial distribution B(n_bins - 1, p) scaled to the number of
   frequencies is fitted to it by least squares over p; its mean and standard deviation are in
   bin units. The first non-empty histogram bin beyond mean + ``n_sd`` standard deviations that
   holds more frequencies than the envelope predicts is the first outlier; its lower edge is the
   amplitude threshold; the highest frequency whose amplitude reaches the threshold is the cut-off.
   Frequencies above it are left out of the feature (:mod:`synergysim.emg.features`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergysim.errors import InputError


@dataclass
class CutoffResult:
    """The cut-off and what led to it (for the paper's Fig. 6).

    ``frequencies_hz``, ``amplitude`` the averaged spectrum (V/√Hz); ``bin_edges`` and ``counts``
    the amplitude histogram; ``envelope`` the fitted binomial counts; ``p``, ``mean_bin``,
    ``sd_bin`` its parameters (bin units); ``threshold`` the amplitude threshold; ``cutoff_hz``.
    """

    cutoff_hz: float
    threshold: float
    frequencies_hz: np.ndarray
    amplitude: np.ndarray
    bin_edges: np.ndarray
    counts: np.ndarray
    envelope: np.ndarray
    p: float
    mean_bin: float
    sd_bin: float
    note: str = ""


def amplitude_spectrum(segment: np.ndarray, rate_hz: float):
    """One-sided amplitude spectral density of a segment (or of each row).

    Returns ``(frequencies_hz, amplitude)`` with amplitude = |rfft| / sqrt(n * rate_hz), in V/√Hz,
    so segments of different lengths are comparable (a stationary signal gives the same level).
    The mean is removed first.
    """
    segment = np.asarray(segment, dtype=float)
    n = segment.shape[-1]
    if n < 4:
        raise InputError("segment", f"a segment of {n} samples is too short for a spectrum")
    centred = segment - segment.mean(axis=-1, keepdims=True)
    amplitude = np.abs(np.fft.rfft(centred, axis=-1)) / np.sqrt(n * rate_hz)
    return np.fft.rfftfreq(n, d=1.0 / rate_hz), amplitude


def average_spectrum(segments, rates_hz, *, resolution_hz: float = 1.0, max_hz: float | None = None):
    """Average amplitude spectrum of many segments (of any lengths and rates) on one grid.

    Parameters
    ----------
    segments : iterable of ndarray (n_samples,)
        EMG segments in volts (e.g. every muscle of every trial of a study).
    rates_hz : float or iterable of float
        Sampling rate of each segment (one value for all).
    resolution_hz : float, default=1.0
        Spacing of the common frequency grid.
    max_hz : float, optional
        Top of the grid; default the lowest Nyquist frequency among the segments.

    Returns
    -------
    frequencies_hz, amplitude (mean over segments, V/√Hz)
    """
    segments = list(segments)
    if not segments:
        raise InputError("segments", "no trial segments to average (were any trials found?)")
    rates = np.broadcast_to(np.asarray(rates_hz, dtype=float), (len(segments),))
    top = float(min(rates) / 2 if max_hz is None else min(max_hz, min(rates) / 2))
    grid = np.arange(0.0, top + resolution_hz / 2, resolution_hz)
    total = np.zeros_like(grid)
    for segment, rate in zip(segments, rates):
        freqs, amplitude = amplitude_spectrum(segment, rate)
        total += np.interp(grid, freqs, amplitude)
    return grid, total / len(segments)


def spectrum_sum(segments, rate_hz: float, *, resolution_hz: float = 1.0):
    """The sum of the amplitude spectra of segments of one rate on the grid 0, 1, 2 ... Hz up to
    its Nyquist frequency: one recording's share of :func:`average_spectrum`, so that the study's
    average can be accumulated recording by recording (:func:`mean_of_spectrum_sums`).

    Returns ``(frequencies_hz, total (V/√Hz summed over segments), n_segments)``.
    """
    return spectra_sum((amplitude_spectrum(segment, rate_hz) for segment in segments), rate_hz,
                       resolution_hz=resolution_hz)


def spectra_sum(spectra, rate_hz: float, *, resolution_hz: float = 1.0):
    """:func:`spectrum_sum` of segments whose spectra are already known: ``spectra`` an iterable of
    ``(frequencies_hz, amplitude)`` from :func:`amplitude_spectrum`, each for one segment (1-D),
    or for several at once (2-D, one row a segment, the rows taken in order). The same sum, in the
    same order, as :func:`spectrum_sum` of the segments; a recording's trials then need their
    spectra only once for this sum and their features (:func:`synergysim.emg.activations.recording_activity`).

    Returns ``(frequencies_hz, total (V/√Hz summed over segments), n_segments)``.
    """
    grid = np.arange(0.0, float(rate_hz) / 2 + resolution_hz / 2, resolution_hz)
    total = np.zeros_like(grid)
    n = 0
    for freqs, amplitude in spectra:
        for row in np.atleast_2d(amplitude):
            total += np.interp(grid, freqs, row)
            n += 1
    return grid, total, n


def mean_of_spectrum_sums(sums):
    """The average spectrum of :func:`average_spectrum` from per-recording :func:`spectrum_sum`
    results ``[(frequencies_hz, total, n_segments), ...]``: their grids cut to the lowest Nyquist
    frequency (the grids share their points), summed and divided by the number of segments.

    Equal to :func:`average_spectrum` of all the segments up to the order of the additions
    (``tests/emg/test_streamed_activations.py``).
    """
    sums = [(f, t, n) for f, t, n in sums if n]
    if not sums:
        raise InputError("segments", "no trial segments to average (were any trials found?)")
    size = min(len(f) for f, _, _ in sums)
    grid = sums[[len(f) for f, _, _ in sums].index(size)][0]
    total = np.zeros(size)
    for _, part, _ in sums:
        total += part[:size]
    return grid, total / sum(n for _, _, n in sums)


def _binomial_fit(counts: np.ndarray):
    from scipy.optimize import minimize_scalar
    from scipy.stats import binom

    n = len(counts) - 1
    k = np.arange(len(counts))
    total = counts.sum()

    def loss(p):
        return float(np.sum((counts - total * binom.pmf(k, n, p)) ** 2))

    fit = minimize_scalar(loss, bounds=(1e-6, 1 - 1e-6), method="bounded")
    p = float(fit.x)
    return p, total * binom.pmf(k, n, p)


def cutoff_frequency(frequencies_hz: np.ndarray, amplitude: np.ndarray, *, n_bins: int = 50,
                     n_sd: float = 1.0, low_hz: float = 20.0) -> CutoffResult:
    """The paper's cut-off: the highest frequency reaching the first-outlier amplitude threshold.

    Parameters
    ----------
    frequencies_hz, amplitude : ndarray
        An (averaged) amplitude spectrum, e.g. from :func:`average_spectrum`.
    n_bins : int, default=50
        Amplitude histogram bins (the binomial has n_bins - 1 trials).
    n_sd : float, default=1.0
        "Outside the standard deviation": outliers lie beyond mean + n_sd * sd of the fit.
    low_hz : float, default=20
        Frequencies below are left out of the histogram (the sensors' 20 Hz high-pass, Sec. 3.1.2;
        the DC bin is no EMG).

    Returns
    -------
    CutoffResult
    """
    frequencies_hz = np.asarray(frequencies_hz, dtype=float)
    amplitude = np.asarray(amplitude, dtype=float)
    keep = frequencies_hz >= low_hz
    freqs, amps = frequencies_hz[keep], amplitude[keep]
    if len(freqs) < 3 or not np.any(amps > 0):
        raise InputError("spectrum", "the averaged spectrum is empty or zero; no cut-off can be found")
    edges = np.linspace(amps.min(), amps.max(), n_bins + 1)
    counts, _ = np.histogram(amps, bins=edges)
    p, envelope = _binomial_fit(counts.astype(float))
    n = n_bins - 1
    mean_bin, sd_bin = n * p, float(np.sqrt(n * p * (1 - p)))
    limit = mean_bin + n_sd * sd_bin
    outliers = [i for i in range(n_bins) if i > limit and counts[i] > 0 and counts[i] > envelope[i]]
    note = ""
    if outliers:
        threshold = float(edges[outliers[0]])
    else:
        threshold = float(edges[-2])
        note = "no outlier beyond the fitted envelope; the top amplitude bin sets the threshold"
    reaching = freqs[amps >= threshold]
    cutoff = float(reaching.max())
    return CutoffResult(cutoff, threshold, frequencies_hz, amplitude, edges, counts, envelope, p,
                        float(mean_bin), sd_bin, note)
