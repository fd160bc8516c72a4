"""The standard (SENIAM-style) surface-EMG pipeline, step by step.

DC offset removal, zero-lag Butterworth band-pass (20-450 Hz, 4th order), full-wave rectification,
linear envelope (6 Hz low-pass), as recommended for surface EMG (Hermens et al. 2000, SENIAM;
Merletti & Di Torino 1999, ISEK standards; Winter 2009, ch. 10 for the linear envelope). Filters are
scipy.signal ``butter`` (second-order sections) applied forwards and backwards by ``sosfiltfilt``:
zero phase lag; ``order`` is the order of the designed filter (the forward-backward pass doubles
its attenuation).

Array functions take ``(emg, rate_hz)``; :func:`envelope_recording` is the Recording wrapper, which
records each step in ``Recording.history``.
"""

from __future__ import annotations

import numpy as np

from synergysim.errors import InputError

#: SENIAM surface-EMG band, Hz (Hermens et al. 2000).
SENIAM_BAND_HZ = (20.0, 450.0)
#: Linear-envelope low-pass, Hz (Winter 2009: 3-10 Hz for isometric work; 6 Hz common).
ENVELOPE_CUTOFF_HZ = 6.0
#: The upper band edge is kept below this fraction of Nyquist.
MAX_NYQUIST_FRACTION = 0.95


def remove_dc(emg: np.ndarray) -> np.ndarray:
    """Subtract each channel's mean (volts in, volts out).

    Examples
    --------
    >>> remove_dc(np.array([[1.0, 2.0, 3.0], [5.0, 5.0, 8.0]]))
    array([[-1.,  0.,  1.],
           [-1., -1.,  2.]])
    """
    emg = np.asarray(emg, dtype=float)
    return emg - emg.mean(axis=-1, keepdims=True)


def band_edges(rate_hz: float, low_hz: float, high_hz: float) -> tuple[float, float, str]:
    """The usable band in Hz at ``rate_hz`` (Hz): ``high_hz`` clipped below 0.95 x Nyquist, with a
    note saying so (else "").

    Examples
    --------
    >>> band_edges(1000.0, 20.0, 450.0)
    (20.0, 450.0, '')
    >>> band_edges(500.0, 20.0, 450.0)[1:]
    (237.5, 'band-pass upper edge 450 Hz is not below Nyquist (250 Hz at 500 Hz); clipped to 237.5 Hz')
    """
    nyquist = rate_hz / 2
    note = ""
    if high_hz >= MAX_NYQUIST_FRACTION * nyquist:
        clipped = MAX_NYQUIST_FRACTION * nyquist
        note = (f"band-pass upper edge {high_hz:g} Hz is not below Nyquist ({nyquist:g} Hz at "
                f"{rate_hz:g} Hz); clipped to {clipped:g} Hz")
        high_hz = clipped
    if not 0 < low_hz < high_hz:
        raise InputError("band_hz", f"impossible band {low_hz:g}-{high_hz:g} Hz at {rate_hz:g} Hz")
    return low_hz, high_hz, note


def bandpass(emg: np.ndarray, rate_hz: float, *, low_hz: float = 20.0, high_hz: float = 450.0,
             order: int = 4) -> np.ndarray:
    """Zero-lag Butterworth band-pass (volts in, volts out); the upper edge is clipped below Nyquist.

    Examples
    --------
    A 5 Hz movement artefact is removed, a 100 Hz component kept at its amplitude:

    >>> rate_hz = 2000.0
    >>> t = np.arange(0, 1, 1 / rate_hz)
    >>> artefact, emg = 2e-3 * np.sin(2 * np.pi * 5 * t), 1e-3 * np.sin(2 * np.pi * 100 * t)
    >>> out = bandpass(artefact + emg, rate_hz)[200:-200]  # away from the edges
    >>> bool(np.allclose(out, emg[200:-200], atol=1e-5))  # within 1 % of the EMG's amplitude
    True
    """
    from scipy.signal import butter, sosfiltfilt

    low_hz, high_hz, _ = band_edges(rate_hz, low_hz, high_hz)
    sos = butter(order, [low_hz, high_hz], btype="bandpass", fs=rate_hz, output="sos")
    return sosfiltfilt(sos, np.asarray(emg, dtype=float), axis=-1)


def rectify(emg: np.ndarray) -> np.ndarray:
    """Full-wave rectification.

    Examples
    --------
    >>> rectify(np.array([-2e-3, 0.0, 1e-3]))
    array([0.002, 0.   , 0.001])
    """
    return np.abs(emg)


def lowpass(signal: np.ndarray, rate_hz: float, *, cutoff_hz: float = ENVELOPE_CUTOFF_HZ, order: int = 4) -> np.ndarray:
    """Zero-lag Butterworth low-pass at ``cutoff_hz`` (Hz) of a signal sampled at ``rate_hz`` (Hz);
    the output has the signal's units (volts for a rectified EMG)."""
    from scipy.signal import butter, sosfiltfilt

    if not 0 < cutoff_hz < rate_hz / 2:
        raise InputError("envelope_hz", f"low-pass cut-off {cutoff_hz:g} Hz impossible at {rate_hz:g} Hz")
    sos = butter(order, cutoff_hz, btype="lowpass", fs=rate_hz, output="sos")
    return sosfiltfilt(sos, np.asarray(signal, dtype=float), axis=-1)


def linear_envelope(emg: np.ndarray, rate_hz: float, *, band_hz: tuple[float, float] = SENIAM_BAND_HZ,
                    envelope_hz: float = ENVELOPE_CUTOFF_HZ, order: int = 4) -> np.ndarray:
    """The standard chain: DC removal, band-pass, rectification, low-pass. Volts (non-negative).

    Examples
    --------
    The envelope of a steady 97 Hz burst of amplitude 1 mV is the mean of a rectified sine,
    2/pi mV:

    >>> rate_hz = 2000.0
    >>> t = np.arange(0, 2, 1 / rate_hz)
    >>> envelope = linear_envelope(1e-3 * np.sin(2 * np.pi * 97 * t), rate_hz)
    >>> round(float(envelope[1000:3000].mean()) * 1e3, 3), round(2 / np.pi, 3)
    (0.637, 0.637)
    """
    filtered = bandpass(remove_dc(emg), rate_hz, low_hz=band_hz[0], high_hz=band_hz[1], order=order)
    # the low-pass can ring slightly below zero; an envelope is an amplitude
    return np.maximum(lowpass(rectify(filtered), rate_hz, cutoff_hz=envelope_hz, order=order), 0.0)


def envelope_recording(recording, *, band_hz: tuple[float, float] = SENIAM_BAND_HZ,
                       envelope_hz: float = ENVELOPE_CUTOFF_HZ, order: int = 4):
    """A copy of ``recording`` whose EMG is the linear envelope (volts); steps go in ``history``."""
    low, high, note = band_edges(recording.rate_hz, *band_hz)
    envelope = linear_envelope(recording.emg, recording.rate_hz, band_hz=(low, high), envelope_hz=envelope_hz, order=order)
    steps = [
        "DC offset removed",
        f"band-pass {low:g}-{high:g} Hz, Butterworth order {order}, zero lag (sosfiltfilt)" + (f" [{note}]" if note else ""),
        "full-wave rectified",
        f"linear envelope: low-pass {envelope_hz:g} Hz, Butterworth order {order}, zero lag",
    ]
    return recording.with_emg(envelope, "; ".join(steps))
