"""The EMG simulator: a recording's timeline of contractions, its trial activations and its channels.

How one channel is made (volts):

``emg(t) = gain * envelope(t) * carrier(t) + noise(t) + offset + line(t) + artefact(t)``

- ``carrier``: unit-variance Gaussian noise shaped by the surface-EMG power spectrum of Shwedyk
  et al. (1977), ``P(f) ~ fh^4 f^2 / ((f^2 + fl^2) (f^2 + fh^2)^2)`` (a first-order high-pass at
  ``fl`` and two first-order low-passes at ``fh``), then by the acquisition band (20-450 Hz: a
  second-order Butterworth high-pass and a fourth-order low-pass). With ``fl`` 25-45 Hz and ``fh``
  70-110 Hz the median frequency is 55-85 Hz, about 85-90 % of the power lies in 20-150 Hz and
  less than 0.1 % above 450 Hz.
- ``envelope``: the muscle's activation, a plateau per contraction reached by raised-cosine ramps
  of 0.3-0.5 s, with a slow +-4 % fluctuation whose mean over each contraction is zero.
  The EMG RMS during a plateau is therefore ``gain * activation``.
- ``gain``: per subject and muscle, 0.5-1.0 mV RMS at activation 1 (surface EMG of a maximal
  contraction of the thigh muscles is of the order of 1 mV, De Luca 1997).
- ``noise``: the electrode and amplifier noise floor, 1.5-4 uV RMS, in the acquisition band.
- ``offset``: a baseline (DC) offset of up to +-20 uV; ``line``: 50 Hz mains interference of
  1-8 uV amplitude with a weaker third harmonic; ``artefact``: now and then a movement artefact,
  a biphasic low-frequency transient (1-4 Hz) of 0.2-1 mV.
- Samples are quantised to 0.1 uV (finer than the Trigno's 16-bit converter).

The trial activations are the subject's pattern at the recording's angle
(:mod:`synergysim.simulation.patterns`) times the trial's effort (0.92-1, or 0.5-0.7 for a
sub-maximal trial) times a trial-to-trial variation of 4 % SD. Every function here draws from the
recording's random stream in a fixed order (:mod:`synergysim.simulation.streams`).

References
----------
Shwedyk E, Balasubramanian R, Scott RN (1977). A nonstationary model for the electromyogram.
IEEE Trans Biomed Eng 24:417-424.
De Luca CJ (1997). The use of surface electromyography in biomechanics. J Appl Biomech 13:135-163.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from synergysim.simulation.patterns import SubjectPattern
from synergysim.simulation.streams import uniform

#: Sample periods in whole microseconds, so the Times column is exact with 6 decimals:
#: 2000, 1976.3, 1953.1, 1926.8, 1923.1 and 1901.1 Hz (the paper: "1.9 kHz", Sec. 3.1.2).
SAMPLE_PERIODS_US: tuple[int, ...] = (500, 506, 512, 519, 520, 526)
#: Acquisition band of the Delsys Trigno sensors, Hz (Sec. 3.1.2).
ACQUISITION_BAND_HZ = (20.0, 450.0)
#: Quantisation of the EMG samples, volts (also the resolution of the Leeds CSV files).
EMG_RESOLUTION_V = 1e-7
EMG_DECIMALS = 7

MAXIMAL_EFFORT = (0.92, 1.0)
SUBMAXIMAL_EFFORT = (0.5, 0.7)
TRIAL_TO_TRIAL_SD = 0.04  # relative variation of a muscle's activation between trials
FLUCTUATION_SD = 0.04  # relative slow fluctuation within a contraction
FLUCTUATION_HZ = 1.5
RAMP_S = (0.3, 0.5)
LEAD_S = (1.5, 2.5)  # quiet time before the first and after the last contraction
NOISE_RMS_V = (1.5e-6, 4e-6)
OFFSET_V = 20e-6
LINE_AMPLITUDE_V = (1e-6, 8e-6)
ARTEFACT_AMPLITUDE_V = (0.2e-3, 1.0e-3)
ARTEFACT_TAU_S = (0.04, 0.12)


def timeline(rng: np.random.Generator, *, n_trials: int, trial_s: float,
             rest_s: float) -> tuple[list[dict], list[tuple[float, float]], float]:
    """The contractions of a recording: lead, (ramp up, plateau, ramp down, rest) x n, tail.

    Returns the trials (``index`` 1-based, ``start_s``/``end_s``/``centre_s`` at the
    half-activation points of the ramps, ``onset_s``/``offset_s`` where the ramps begin and end,
    ``plateau_start_s``/``plateau_end_s``), each trial's (ramp up, ramp down) in seconds and the
    recording's duration in seconds.
    """
    trials: list[dict] = []
    ramps: list[tuple[float, float]] = []
    clock = float(uniform(rng, LEAD_S))
    for index in range(1, n_trials + 1):
        ramp_up, ramp_down = (round(float(r), 3) for r in uniform(rng, RAMP_S, 2))
        duration = trial_s * float(rng.uniform(0.96, 1.04))
        onset = round(clock, 6)
        start = round(onset + ramp_up / 2, 6)
        end = round(start + duration, 6)
        offset = round(end + ramp_down / 2, 6)
        trials.append({
            "index": index, "start_s": start, "end_s": end, "centre_s": round((start + end) / 2, 6),
            "onset_s": onset, "offset_s": offset,
            "plateau_start_s": round(onset + ramp_up, 6), "plateau_end_s": round(offset - ramp_down, 6),
        })
        ramps.append((ramp_up, ramp_down))
        clock = offset + (rest_s * float(rng.uniform(0.85, 1.15)) if index < n_trials else 0.0)
    duration_s = clock + float(uniform(rng, LEAD_S))
    return trials, ramps, duration_s


def trial_activations(rng: np.random.Generator, trials: list[dict], full: dict[str, float],
                      submaximal: set[int]) -> None:
    """Add ``effort``, ``submaximal`` and ``activations`` {channel: [0, 1]} to each trial (in
    place): ``full`` (the activation of each channel at full effort, in channel order) x the
    trial's effort x a trial-to-trial variation; trials in ``submaximal`` (1-based) get 0.5-0.7."""
    n_trials = len(trials)
    maximal_effort = uniform(rng, MAXIMAL_EFFORT, n_trials)
    submaximal_effort = uniform(rng, SUBMAXIMAL_EFFORT, n_trials)
    variation = np.clip(rng.normal(0.0, TRIAL_TO_TRIAL_SD, (n_trials, len(full))), -0.1, 0.1)
    for k, trial in enumerate(trials):
        is_sub = trial["index"] in submaximal
        effort = round(float(submaximal_effort[k] if is_sub else maximal_effort[k]), 4)
        trial["effort"] = effort
        trial["submaximal"] = is_sub
        trial["activations"] = {
            m: round(float(np.clip(full[m] * effort * (1.0 + variation[k, j]), 0.0, 1.0)), 6)
            for j, m in enumerate(full)
        }


def band_sos(rate_hz: float) -> np.ndarray:
    """The acquisition band (:data:`ACQUISITION_BAND_HZ`) as second-order sections."""
    return _band_sos(float(rate_hz)).copy()


def shwedyk_sos(fl_hz: float, fh_hz: float, rate_hz: float) -> np.ndarray:
    """Shwedyk et al. (1977) EMG spectrum as a filter: high-pass at fl, two low-passes at fh."""
    return _shwedyk_sos(float(fl_hz), float(fh_hz), float(rate_hz)).copy()


# The filters are designed once per rate and spectrum (a subject's channels keep their spectra at every angle);
# the cached arrays are only handed out as copies.
@lru_cache(maxsize=64)
def _band_sos(rate_hz: float) -> np.ndarray:
    from scipy import signal

    low, high = ACQUISITION_BAND_HZ
    return np.vstack([
        signal.butter(2, low, "highpass", fs=rate_hz, output="sos"),
        signal.butter(4, high, "lowpass", fs=rate_hz, output="sos"),
    ])


@lru_cache(maxsize=1024)
def _shwedyk_sos(fl_hz: float, fh_hz: float, rate_hz: float) -> np.ndarray:
    from scipy import signal

    lowpass = signal.butter(1, fh_hz, "lowpass", fs=rate_hz, output="sos")
    return np.vstack([signal.butter(1, fl_hz, "highpass", fs=rate_hz, output="sos"), lowpass, lowpass])


def coloured_noise(rng: np.random.Generator, sos: np.ndarray, n: int, warmup: int) -> np.ndarray:
    """Unit-variance Gaussian noise of ``n`` samples filtered by ``sos`` (start transient dropped)."""
    from scipy import signal

    x = signal.sosfilt(sos, rng.standard_normal(n + warmup))[warmup:]
    return x / x.std()


def contraction_shape(t: np.ndarray, trial: dict, ramp_up_s: float, ramp_down_s: float) -> np.ndarray:
    """0 at rest, 1 on the plateau, raised-cosine ramps centred on the trial's start and end."""
    shape = np.zeros_like(t)
    onset, offset = trial["onset_s"], trial["offset_s"]
    up = (t >= onset) & (t < onset + ramp_up_s)
    shape[up] = 0.5 * (1.0 - np.cos(np.pi * (t[up] - onset) / ramp_up_s))
    shape[(t >= onset + ramp_up_s) & (t <= offset - ramp_down_s)] = 1.0
    down = (t > offset - ramp_down_s) & (t <= offset)
    shape[down] = 0.5 * (1.0 + np.cos(np.pi * (t[down] - (offset - ramp_down_s)) / ramp_down_s))
    return shape


def artefact(t: np.ndarray, time_s: float, amplitude_v: float, tau_s: float) -> np.ndarray:
    """A biphasic low-frequency transient (first derivative of a Gaussian), peak ``amplitude_v``."""
    u = (t - time_s) / tau_s
    return amplitude_v * u * np.exp(0.5 * (1.0 - u * u))


def emg_channels(rng: np.random.Generator, t: np.ndarray, rate_hz: float, trials: list[dict],
                 shapes: list[np.ndarray], pattern: SubjectPattern, *, line_hz: float,
                 keep_envelopes: bool = False) -> tuple[np.ndarray, np.ndarray | None, dict[str, dict]]:
    """The EMG of every channel of ``pattern`` (volts, not yet quantised), channel by channel.

    Parameters
    ----------
    t : array (n,)
        Sample times, seconds.
    trials, shapes
        The trials with their activations (:func:`trial_activations`) and each trial's
        contraction shape over ``t`` (:func:`contraction_shape`).
    pattern : SubjectPattern
        The subject's gains and spectra; its channels are the rows, in its order.
    line_hz : float
        Mains frequency, Hz.
    keep_envelopes : bool, default=False
        Also return the true activation of each channel over time (the dynamometer's input).

    Returns
    -------
    emg : array (n_channels, n)
    envelopes : array (n_channels, n) or None
    channels : dict
        Per channel ``emg_gain_v``, ``noise_rms_v``, ``dc_offset_v``, ``line_amplitude_v``,
        ``spectrum_fl_hz``, ``spectrum_fh_hz`` (the ground truth's ``channels``).
    """
    from scipy import signal

    names = pattern.channels
    n_samples = len(t)
    band = band_sos(rate_hz)
    warmup = int(rate_hz)  # 1 s of filter run-in, dropped
    fluctuation_sos = signal.butter(2, FLUCTUATION_HZ, "lowpass", fs=rate_hz, output="sos")
    emg = np.empty((len(names), n_samples))
    envelopes = np.zeros((len(names), n_samples)) if keep_envelopes else None
    channels: dict[str, dict] = {}
    # what every channel shares: each contraction's samples and shape there, the mains' phase advance
    contractions = []
    for shape in shapes:
        inside = np.flatnonzero(shape > 0)
        contractions.append((inside, shape[inside]))
    line_arg = 2 * np.pi * line_hz * t
    line3_arg = 2 * np.pi * 3 * line_hz * t
    for j, m in enumerate(names):
        fl, fh = pattern.spectrum_hz[m]
        carrier = coloured_noise(rng, np.vstack([shwedyk_sos(fl, fh, rate_hz), band]), n_samples, warmup)
        fluctuation = coloured_noise(rng, fluctuation_sos, n_samples, warmup) * FLUCTUATION_SD
        envelope = np.zeros(n_samples)
        for (inside, weights), trial in zip(contractions, trials):
            during = fluctuation[inside]
            # zero mean over the contraction (weighted by its shape), so its RMS is the truth
            wobble = during - np.average(during, weights=weights)
            envelope[inside] += trial["activations"][m] * weights * (1.0 + wobble)
        if envelopes is not None:
            envelopes[j] = envelope
        noise_rms = round(float(uniform(rng, NOISE_RMS_V)), 9)
        noise = coloured_noise(rng, band, n_samples, warmup) * noise_rms
        offset_v = round(float(rng.uniform(-OFFSET_V, OFFSET_V)), 9)
        line_v = round(float(uniform(rng, LINE_AMPLITUDE_V)), 9)
        phase, phase3 = rng.uniform(0.0, 2 * np.pi, 2)
        line = line_v * (np.sin(line_arg + phase) + 0.2 * np.sin(line3_arg + phase3))
        emg[j] = pattern.emg_gain_v[m] * envelope * carrier + noise + offset_v + line
        channels[m] = {
            "emg_gain_v": pattern.emg_gain_v[m], "noise_rms_v": noise_rms, "dc_offset_v": offset_v,
            "line_amplitude_v": line_v, "spectrum_fl_hz": fl, "spectrum_fh_hz": fh,
        }
    return emg, envelopes, channels


def movement_artefact(rng: np.random.Generator, emg: np.ndarray, t: np.ndarray, trials: list[dict],
                      duration_s: float, *, probability: float, names: tuple[str, ...]) -> list[dict]:
    """Now and then (``probability``) a movement artefact on one channel, mostly at the start or
    end of a contraction, added to ``emg`` in place; the list of those added (the truth's
    ``artefacts``: ``muscle``, ``time_s``, ``amplitude_v``, ``duration_s``)."""
    artefacts = []
    if rng.random() < probability:
        j = int(rng.integers(len(names)))
        if rng.random() < 0.7:
            trial = trials[int(rng.integers(len(trials)))]
            time_s = trial["onset_s" if rng.random() < 0.5 else "offset_s"] + float(rng.uniform(-0.3, 0.3))
        else:
            time_s = float(rng.uniform(0.5, duration_s - 0.5))
        time_s = round(min(max(time_s, 0.2), duration_s - 0.2), 6)
        amplitude = round(float(uniform(rng, ARTEFACT_AMPLITUDE_V)) * float(rng.choice((-1.0, 1.0))), 9)
        tau = round(float(uniform(rng, ARTEFACT_TAU_S)), 4)
        emg[j] += artefact(t, time_s, amplitude, tau)
        artefacts.append({
            "muscle": names[j], "time_s": time_s, "amplitude_v": amplitude, "duration_s": round(6 * tau, 4),
        })
    return artefacts


def quantise(emg: np.ndarray) -> np.ndarray:
    """EMG rounded to :data:`EMG_RESOLUTION_V` (``+ 0.0`` turns -0.0 into 0.0)."""
    return np.round(emg, EMG_DECIMALS) + 0.0
