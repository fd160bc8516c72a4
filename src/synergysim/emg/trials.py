"""Trial localisation: where in a recording are the contractions?

The paper's method (Feldotto et al. 2022, Sec. 4.1.1 "Trial Localisation"): a spectrogram per
muscle, summed over muscles into one *activity spectrogram*, summed over frequencies into an
*activity curve*; time points where the curve exceeds a threshold set from the signal-to-noise
ratio are *activity events*; K-means (k = the number of trials, 6 in the study) clusters the events
into trials; a trial's centre is the median time of its events and its extent their span.

What this implementation adds, each a keyword with the default given:

- The threshold is set on a decibel scale between the noise floor (a low percentile of the curve,
  the rest between contractions) and the activity level (a high percentile):
  ``threshold = noise * (activity / noise) ** threshold_fraction`` (0.5: the geometric middle).
  If the activity is less than ``min_snr_db`` above the noise, the recording holds no contraction
  and **no trial** is returned (never ``k`` invented ones).
- Runs of events shorter than ``min_event_run_s`` are dropped before clustering (a movement or
  electrode artefact is short; a 5 s contraction is not).
- **More bouts than k** (a stray movement in a rest): bouts closer than ``max_gap_s`` are joined,
  then the k longest bouts are kept, so a stray burst never stretches a trial over a rest.
- **Fewer contractions than k.** Events separated by less than ``min_rest_s`` belong to one
  *bout* of activity; K-means never gets more clusters than there are bouts, clusters whose events
  are closer than ``min_rest_s`` are merged, and clusters shorter than ``min_trial_s`` are
  rejected. So a recording with 3 contractions gives 3 trials even when 6 are asked for.
- ``n_trials="auto"`` chooses k by the silhouette score of the event times (scikit-learn).
- Contractions separated by short pauses are found one by one: a pause of ``min_rest_s`` (0.3 s)
  below the threshold separates two bouts (the 0.25 s spectrogram window still resolves it), and
  ``min_trial_s`` rejects fragments.
- The spectrogram's windowed segments are zero-padded to a length with a fast FFT
  (``nfft="fast"``, :func:`segment_lengths`): the study's rates give awkward segment lengths
  (482 = 2 x 241 samples at 1926.8 Hz) that pocketfft transforms about 9 times slower. The
  window stays ``window_s``; ``activity_spectrogram(..., nfft="nperseg")`` is the unpadded
  spectrogram of before.
- Trials can instead be given: :func:`trials_from_events`, :func:`trials_from_table`.

**Recordings without rest** (a sustained hold, contractions back to back): the EMG then has no
noise floor to set a threshold from, and :func:`locate_activity` finds no contraction. The
Recording wrapper :func:`locate_recording_activity` then looks at what else was recorded, in
this order, and says which it used (``Localisation.method``):

1. start/end event pairs (:func:`trials_from_event_pairs`: events whose names say start/onset/begin
   and stop/end/offset, alternating);
2. a torque or force channel (:func:`contractions_from_force`): its plateaus above its rest
   baseline.

With neither, no trial is returned and the notes say to give the trials (``--times`` /
``--event``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from synergysim.errors import InputError

#: Trials per recording in the paper's study (Feldotto et al. 2022, Sec. 3.1.1).
PAPER_N_TRIALS = 6
#: Contraction length in the paper's study, seconds (Sec. 3.1.1).
PAPER_TRIAL_S = 5.0


@dataclass(frozen=True)
class Trial:
    """One contraction: 1-based ``index`` and its span and centre in seconds from the start."""

    index: int
    start_s: float
    end_s: float
    centre_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def as_dict(self) -> dict:
        return {"index": self.index, "start_s": self.start_s, "end_s": self.end_s, "centre_s": self.centre_s}


@dataclass
class Localisation:
    """Everything :func:`locate_activity` computed (what the paper's Fig. 5 shows).

    ``frequencies_hz`` (n_freq,), ``times_s`` (n_times,), ``spectrogram`` (n_freq, n_times) summed
    over muscles (V²/Hz), ``curve`` (n_times,) the activity curve, ``threshold`` on it, ``noise``
    and ``activity`` levels, ``snr_db``, ``events`` (bool mask over ``times_s``, after dropping
    short runs), ``trials`` and ``notes`` (what was rejected or merged, in words); ``method`` where
    the trials come from: ``emg`` (the paper's localisation), ``events`` or ``torque``/``force``
    (a recording without rest, see the module docstring); ``nperseg`` the spectrogram's segment
    (window) length and ``nfft`` the FFT length its segments are zero-padded to, in samples (the
    frequency grid is ``rate_hz / nfft``; see :func:`activity_spectrogram`).
    """

    frequencies_hz: np.ndarray
    times_s: np.ndarray
    spectrogram: np.ndarray
    curve: np.ndarray
    threshold: float
    noise: float
    activity: float
    snr_db: float
    events: np.ndarray
    trials: list[Trial]
    n_trials_requested: int | str
    notes: list[str] = field(default_factory=list)
    method: str = "emg"
    nperseg: int | None = None
    nfft: int | None = None


def segment_lengths(rate_hz: float, *, window_s: float = 0.25, nfft: int | str = "fast") -> tuple[int, int]:
    """The activity spectrogram's segment length and FFT length, in samples: ``(nperseg, nfft)``.

    ``nperseg = round(window_s * rate_hz)`` (at least 8). ``nfft``: ``"fast"`` (the default) the
    smallest length from ``nperseg`` up whose real FFT is fast (``scipy.fft.next_fast_len(nperseg,
    real=True)``, a product of small primes: 482 -> 486 at the paper's 1926.8 Hz, where 482 =
    2 x 241 makes pocketfft fall back to Bluestein's algorithm, about 9 times slower);
    ``"nperseg"`` no zero padding (scipy's default, the localisation before issue 22); or a whole
    number of at least ``nperseg``. InputError naming ``nfft`` otherwise.
    """
    from scipy import fft as sp_fft

    nperseg = max(8, int(round(window_s * rate_hz)))
    if isinstance(nfft, str) and nfft in ("fast", "nperseg"):
        return nperseg, (sp_fft.next_fast_len(nperseg, real=True) if nfft == "fast" else nperseg)
    if isinstance(nfft, (bool, np.bool_)) or not isinstance(nfft, (int, np.integer)):
        raise InputError("nfft", f"expected 'fast', 'nperseg' or a whole number of samples, got {nfft!r}")
    if nfft < nperseg:
        raise InputError("nfft", f"an FFT of {nfft} samples is shorter than the {window_s} s window "
                         f"({nperseg} samples at {rate_hz:g} Hz)")
    return nperseg, int(nfft)


def activity_spectrogram(
    emg: np.ndarray,
    rate_hz: float,
    *,
    window_s: float = 0.25,
    overlap: float = 0.5,
    band_hz: tuple[float, float] | None = (20.0, 450.0),
    nfft: int | str = "fast",
):
    """Spectrogram of each channel (scipy.signal.spectrogram's), summed over channels.

    Parameters
    ----------
    emg : ndarray, shape (n_channels, n_samples)
        EMG in volts.
    rate_hz : float
        Sampling rate in Hz.
    window_s : float, default=0.25
        Segment length in seconds (Hann window).
    overlap : float, default=0.5
        Fraction of a segment shared with the next.
    band_hz : (low, high) or None, default=(20, 450)
        Frequencies kept, Hz: the recording bandwidth of the paper's Delsys Trigno sensors
        (Sec. 3.1.2); the upper edge is clipped at Nyquist. None keeps every frequency.
    nfft : "fast", "nperseg" or int, default="fast"
        FFT length each windowed segment is zero-padded to (:func:`segment_lengths`): by default
        the next length with a fast real FFT; the window stays ``window_s``, only the frequency
        grid (``rate_hz / nfft``) is finer. ``"nperseg"``: no padding, as before issue 22.

    Returns
    -------
    frequencies_hz (n_freq,), times_s (n_times,) segment centres, power (n_freq, n_times) in V²/Hz.

    Notes
    -----
    The power is ``scipy.signal.spectrogram(emg, fs=rate_hz, window="hann", nperseg,
    noverlap, nfft, detrend="constant")`` (PSD scaling, one-sided) summed over the channels, bit
    for bit (``tests/emg/test_trials.py``), computed with scipy's own steps (segments, mean
    removed, Hann window, ``scipy.fft.rfft`` zero-padded to ``nfft``), one channel at a time, and
    squared, scaled and summed only in the kept band, without scipy's complex copies of every
    frequency (``benchmarks/bench_localisation.py`` measures the padding, ``bench_fitness.py``
    the rest).
    """
    from scipy import fft as sp_fft
    from scipy.signal import get_window

    emg = np.atleast_2d(np.asarray(emg, dtype=float))
    nperseg, nfft = segment_lengths(rate_hz, window_s=window_s, nfft=nfft)
    if nperseg > emg.shape[1]:
        raise InputError("window_s", f"a {window_s} s window is longer than the recording")
    noverlap = min(nperseg - 1, int(round(overlap * nperseg)))
    step = nperseg - noverlap
    win = get_window("hann", nperseg)
    scale = 1.0 / (rate_hz * (win * win).sum())
    freqs = sp_fft.rfftfreq(nfft, 1 / rate_hz)
    keep = np.ones(freqs.size, bool)
    if band_hz is not None:
        low, high = band_hz
        keep = (freqs >= low) & (freqs <= min(high, rate_hz / 2))
    bins = np.flatnonzero(keep)
    kept = slice(bins[0], bins[-1] + 1) if bins.size else slice(0, 0)  # a band is one run of bins
    # one-sided density: every bin but 0 (and Nyquist for an even FFT length) counted twice
    doubled = (bins > 0) & ((bins < nfft // 2) if nfft % 2 == 0 else True)
    doubled = slice(None) if doubled.all() else doubled  # the EMG band: every kept bin
    times = np.arange(nperseg / 2, emg.shape[-1] - nperseg / 2 + 1, step) / float(rate_hz)
    total = None
    # one channel's segments, zero-padded to nfft once (the FFT then copies nothing)
    padded = np.zeros(((emg.shape[1] - nperseg) // step + 1, nfft))
    detrended = padded[:, :nperseg]
    for channel in emg:  # one channel at a time: its segments stay in the cache
        # scipy.signal's steps: segments, their mean removed, the window, the real FFT (zero-padded)
        segments = np.lib.stride_tricks.sliding_window_view(channel, window_shape=nperseg)[::step]
        segments = np.subtract(segments, np.mean(segments, -1, keepdims=True), out=detrended)
        segments *= win
        spectrum = sp_fft.rfft(padded)[:, kept]  # (n_times, n_kept)
        power = np.conjugate(spectrum) * spectrum  # scipy's product (numpy's complex rounding)
        power *= scale
        power[:, doubled] *= 2
        # summed over the channels in their order, as numpy sums scipy's (channel, ...) array
        total = power.real.copy() if total is None else np.add(total, power.real, out=total)
    # (n_freq, n_times) laid out as scipy's sum was (C order after the band's selection, time-major
    # without one), so the activity curve, its sum over frequencies, adds in the same order
    return freqs[keep], times, (total.T if band_hz is None else np.ascontiguousarray(total.T))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True in a 1-D bool mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def locate_activity(
    emg: np.ndarray,
    rate_hz: float,
    *,
    n_trials: int | str = PAPER_N_TRIALS,
    window_s: float = 0.25,
    overlap: float = 0.5,
    band_hz: tuple[float, float] | None = (20.0, 450.0),
    nfft: int | str = "fast",
    noise_percentile: float = 10.0,
    activity_percentile: float = 99.0,
    threshold_fraction: float = 0.5,
    min_snr_db: float = 6.0,
    min_event_run_s: float = 0.5,
    min_rest_s: float = 0.3,
    min_trial_s: float = 1.0,
    max_gap_s: float = 3.0,
    max_trials: int = 20,
    random_state: int = 0,
    n_init: int = 10,
) -> Localisation:
    """Localise the contractions of one recording (array level; see the module docstring).

    Parameters
    ----------
    emg : ndarray, shape (n_channels, n_samples)
        EMG in volts (the muscles to sum over).
    rate_hz : float
        Sampling rate, Hz (no default).
    n_trials : int or "auto", default=6
        k of K-means (the paper's 6 contractions per recording), or "auto" to choose k by the
        silhouette score between 2 and ``max_trials``.
    window_s, overlap, band_hz, nfft
        Spectrogram settings, see :func:`activity_spectrogram`; by default its segments are
        zero-padded to a fast FFT length (``nfft="fast"``; ``"nperseg"`` as before issue 22; the
        result's ``nperseg`` and ``nfft`` say the lengths).
    noise_percentile, activity_percentile : float, default=10, 99
        Percentiles of the activity curve taken as the noise floor and the activity level.
    threshold_fraction : float, default=0.5
        Where the threshold sits between them on a dB scale (0 = noise, 1 = activity).
    min_snr_db : float, default=6
        Below this activity-to-noise ratio (dB) the recording has no contraction: no trials.
    min_event_run_s : float, default=0.5
        Runs of events shorter than this (s) are artefacts and dropped.
    min_rest_s : float, default=0.3
        Events closer than this (s) belong to the same contraction; a longer pause below the
        threshold separates two contractions.
    min_trial_s : float, default=1.0
        Clusters spanning less than this (s) are rejected.
    max_gap_s : float, default=3.0
        Only when there are more bouts than ``n_trials``: bouts closer than this (s) are joined
        (one contraction with a dip), then the ``n_trials`` longest are kept (a stray movement
        is short; a contraction, even a weak one, lasts).
    random_state, n_init : int
        K-means seed and restarts (scikit-learn ``KMeans``).

    Returns
    -------
    Localisation
    """
    from sklearn.cluster import KMeans

    if not (n_trials == "auto" or (isinstance(n_trials, (int, np.integer)) and n_trials >= 1)):
        raise InputError("n_trials", f"expected a positive whole number or 'auto', got {n_trials!r}")
    if not 0 < threshold_fraction < 1:
        raise InputError("threshold_fraction", f"must lie between 0 and 1, got {threshold_fraction}")
    nperseg, nfft = segment_lengths(rate_hz, window_s=window_s, nfft=nfft)
    freqs, times, power = activity_spectrogram(emg, rate_hz, window_s=window_s, overlap=overlap, band_hz=band_hz,
                                               nfft=nfft)
    curve = power.sum(axis=0)
    hop_s = float(times[1] - times[0]) if len(times) > 1 else window_s
    notes: list[str] = []
    noise = float(np.percentile(curve, noise_percentile))
    activity = float(np.percentile(curve, activity_percentile))
    tiny = np.finfo(float).tiny
    snr_db = 10.0 * np.log10(max(activity, tiny) / max(noise, tiny))
    log_noise, log_activity = np.log(max(noise, tiny)), np.log(max(activity, tiny))
    threshold = float(np.exp(log_noise + threshold_fraction * (log_activity - log_noise)))
    result = Localisation(freqs, times, power, curve, threshold, noise, activity, float(snr_db),
                          np.zeros(len(times), bool), [], n_trials, notes, nperseg=nperseg, nfft=nfft)
    if not np.isfinite(snr_db) or snr_db < min_snr_db:
        notes.append(f"no contraction: activity only {snr_db:.1f} dB above the noise floor (< {min_snr_db} dB)")
        return result

    events = curve > threshold
    min_run = max(1, int(np.ceil(min_event_run_s / hop_s)))
    for first, last in _runs(events):
        if last - first + 1 < min_run:
            events[first:last + 1] = False
            notes.append(f"dropped a {(last - first + 1) * hop_s:.2f} s burst at {times[first]:.2f} s "
                         f"(shorter than {min_event_run_s} s)")
    result.events = events
    event_times = times[events]
    if len(event_times) == 0:
        notes.append("no activity lasting long enough to be a contraction")
        return result

    bouts = np.split(event_times, np.flatnonzero(np.diff(event_times) >= min_rest_s) + 1)
    if n_trials != "auto" and len(bouts) > int(n_trials):
        # more bouts than trials: first join fragments of one contraction, then keep the longest
        joined = [bouts[0]]
        for bout in bouts[1:]:
            if bout.min() - joined[-1].max() < max_gap_s:
                joined[-1] = np.concatenate([joined[-1], bout])
            else:
                joined.append(bout)
        if len(joined) > int(n_trials):
            keep = sorted(np.argsort([-len(b) for b in joined], kind="stable")[: int(n_trials)])
            for i in sorted(set(range(len(joined))) - set(keep)):
                notes.append(f"dropped a {len(joined[i]) * hop_s:.2f} s bout of activity at {joined[i].min():.2f} s "
                             f"(more bouts than the {n_trials} trials; the longest are kept)")
            joined = [joined[i] for i in keep]
        event_times = np.concatenate(joined)
        kept = np.isin(times, event_times)
        result.events = events & kept
        bouts = joined
    n_bouts = len(bouts)
    if n_trials == "auto":
        k = _choose_k_by_silhouette(event_times, max_k=min(max_trials, n_bouts), random_state=random_state, n_init=n_init)
    else:
        k = int(n_trials)
        if n_bouts < k:
            notes.append(f"{n_bouts} separate bouts of activity, fewer than the {k} trials asked for: k = {n_bouts}")
            k = n_bouts
    if k == 1:
        labels = np.zeros(len(event_times), int)
    else:
        with _single_thread():
            labels = KMeans(n_clusters=k, n_init=n_init, random_state=random_state).fit_predict(event_times[:, None])

    # Order clusters in time, then merge neighbours not separated by a rest.
    clusters = sorted((event_times[labels == c] for c in np.unique(labels)), key=lambda t: t.min())
    merged: list[np.ndarray] = [clusters[0]]
    for cluster in clusters[1:]:
        if cluster.min() - merged[-1].max() < min_rest_s:
            notes.append(f"merged two clusters at {merged[-1].max():.2f} s / {cluster.min():.2f} s (no rest between)")
            merged[-1] = np.concatenate([merged[-1], cluster])
        else:
            merged.append(cluster)
    trials = []
    half = hop_s / 2
    duration = emg.shape[-1] / rate_hz
    for cluster in merged:
        start, end = max(0.0, float(cluster.min()) - half), min(duration, float(cluster.max()) + half)
        if end - start < min_trial_s:
            notes.append(f"rejected a {end - start:.2f} s cluster at {start:.2f} s (shorter than {min_trial_s} s)")
            continue
        trials.append(Trial(len(trials) + 1, start, end, float(np.median(cluster))))
    result.trials = trials
    return result


_THREADPOOLS = []


def _single_thread():
    """K-means of a few hundred 1-D points is fastest on one thread (OpenMP start-up costs more
    than the work, badly so on a loaded machine).

    The thread pools are looked up once per process (``threadpoolctl.ThreadpoolController``,
    made after scikit-learn's K-means, and so its OpenMP runtime, is imported): a look-up scans
    every loaded library, several milliseconds in a study's process, once per recording before.
    """
    from threadpoolctl import ThreadpoolController

    if not _THREADPOOLS:
        _THREADPOOLS.append(ThreadpoolController())
    return _THREADPOOLS[0].limit(limits=1, user_api="openmp")


def _choose_k_by_silhouette(event_times, *, max_k, random_state, n_init) -> int:
    from sklearn.cluster import KMeans
    from sklearn.metrics import silhouette_score

    if max_k < 2 or len(event_times) < 3:
        return 1
    scores = {}
    with _single_thread():
        for k in range(2, min(max_k, len(event_times) - 1) + 1):
            labels = KMeans(n_clusters=k, n_init=n_init, random_state=random_state).fit_predict(event_times[:, None])
            scores[k] = silhouette_score(event_times[:, None], labels)
    return max(scores, key=scores.get)


def localise_trials(recording, *, n_trials: int | str = PAPER_N_TRIALS, muscles=None, from_signals: bool = True,
                    **params) -> list[Trial]:
    """The contractions of a :class:`~synergysim.recording.Recording` (see :func:`locate_activity`).

    ``muscles`` limits the channels summed (default: all); ``from_signals``: without rest in the
    EMG, take the contractions from event pairs or a torque/force channel (module docstring);
    ``params`` go to :func:`locate_activity`. Returns an empty list for a recording without
    contraction.
    """
    return locate_recording_activity(recording, n_trials=n_trials, muscles=muscles, from_signals=from_signals,
                                     **params).trials


def locate_recording_activity(recording, *, n_trials: int | str = PAPER_N_TRIALS, muscles=None,
                              from_signals: bool = True, **params) -> Localisation:
    """:func:`locate_activity` on a Recording, keeping all intermediate results (for the figures).

    When the EMG gives no trial and ``from_signals`` is true, the trials come from start/end event
    pairs or from a torque/force channel (``Localisation.method`` says which, the notes why); when
    nothing gives a trial, the last note says what to do.
    """
    emg = _select_channels(recording, muscles)
    try:
        found = locate_activity(emg, recording.rate_hz, n_trials=n_trials, **params)
    except InputError as error:
        if error.source in (None, "window_s", "nfft"):
            raise InputError(recording.source, error.reason) from None
        raise
    if found.trials or not from_signals:
        return found
    paired = trials_from_event_pairs(recording.events, duration_s=recording.duration_s)
    if paired:
        found.trials, found.method = paired, "events"
        found.notes.append(f"the EMG gives no trial; {len(paired)} trial(s) from the start/end event pairs "
                           f"({paired[0].start_s:.2f}-{paired[-1].end_s:.2f} s)")
        return found
    signal = next((recording.aux[name] for name in ("torque", "force") if name in recording.aux), None)
    if signal is not None:
        trials, notes = contractions_from_force(signal.data, signal.rate_hz, n_trials=n_trials,
                                                activity=(found.times_s, found.curve), name=signal.name)
        if trials:
            found.trials, found.method = trials, signal.name
            found.notes.append(f"the EMG gives no trial; {len(trials)} contraction(s) from the {signal.name} "
                               "channel's plateaus above its rest baseline")
            found.notes.extend(notes)
            return found
        found.notes.extend(notes)
    found.notes.append(no_trial_advice(recording, found))
    return found


def no_trial_advice(recording, found: Localisation) -> str:
    """What to do when nothing gives a trial (the message ends with the options that give them)."""
    had = []
    if not found.trials and np.isfinite(found.snr_db):
        had.append(f"the EMG has no rest to tell contractions from (activity {found.snr_db:.1f} dB above its floor)"
                   if found.snr_db < 6.0 else "the EMG localisation found no contraction")
    signal = next((name for name in ("torque", "force") if name in recording.aux), None)
    had.append(f"the {signal} channel shows no plateau above a rest baseline" if signal else
               "there is no torque or force channel")
    names = sorted({e.name for e in recording.events})
    had.append(f"no start/end event pairs (events: {', '.join(names[:6])})" if names else "no events")
    return ("no trial found: " + "; ".join(had) + ". Give the trials: --times trials.csv (start_s, end_s) or "
            "--event NAME [--duration S | --event-end NAME] (trials= in Python)")


#: Words in an event name that mark the start and the end of a trial.
START_WORDS = ("start", "onset", "begin", "on")
END_WORDS = ("stop", "end", "offset", "off")


def _event_kind(name: str) -> str | None:
    import re

    words = set(re.split(r"[^a-z]+", name.lower()))
    start, end = bool(words & set(START_WORDS)), bool(words & set(END_WORDS))
    return "start" if start and not end else "end" if end and not start else None


def trials_from_event_pairs(events, *, duration_s: float | None = None) -> list[Trial]:
    """Trials from events that say where trials start and end, when they alternate.

    An event whose name holds a start word (:data:`START_WORDS`: ``start``, ``onset``, ``begin``,
    ``on``) opens a trial and the next with an end word (:data:`END_WORDS`) closes it, e.g. C3D
    ``General Onset`` / ``General Offset``. Returns [] unless every start is followed by an end
    before the next start (anything else is ambiguous: give ``--event``).
    """
    marks = sorted(((e.time_s, _event_kind(e.name)) for e in events if _event_kind(e.name)), key=lambda m: m[0])
    if len(marks) < 2 or len(marks) % 2:
        return []
    trials = []
    for i in range(0, len(marks), 2):
        (start, first), (end, second) = marks[i], marks[i + 1]
        if first != "start" or second != "end" or not end > start:
            return []
        if duration_s is not None and (start < 0 or end > duration_s + 1e-9):
            return []
        trials.append(Trial(len(trials) + 1, float(start), float(end), float((start + end) / 2)))
    return trials


def contractions_from_force(signal, rate_hz: float, *, n_trials: int | str = "auto", activity=None,
                            name: str = "torque", smooth_s: float = 0.1, rest_percentile: float = 5.0,
                            plateau_percentile: float = 95.0, threshold_fraction: float = 0.5,
                            min_separation: float = 2.0, min_contrast: float = 10.0, min_trial_s: float = 1.0,
                            min_pause_s: float = 0.2) -> tuple[list[Trial], list[str]]:
    """Contractions as plateaus of a torque or force signal above its rest baseline.

    Parameters
    ----------
    signal : ndarray, shape (n_samples,)
        Torque or force in any unit (calibrated or not); either sign.
    rate_hz : float
        Its sampling rate, Hz.
    n_trials : int or "auto", default="auto"
        At most this many (the longest are kept); "auto" keeps all.
    activity : (times_s, curve), optional
        The EMG activity curve (:func:`locate_activity`): the contraction direction is the sign of
        the signal's correlation with it (muscles are active when the torque leaves its rest);
        without it, or when the correlation is weak (|r| < 0.2), the longer tail of the signal
        from its median.
    smooth_s : float, default=0.1
        Moving-average window, s.
    rest_percentile, plateau_percentile : float, default=5, 95
        Percentiles of the (direction-signed, smoothed) signal taken as rest baseline and plateau.
    threshold_fraction : float, default=0.5
        Where the threshold sits between them.
    min_separation : float, default=2.0
        The two sides of the threshold must be two clusters: (mean above - mean below) at least
        this many times (sd above + sd below). A uniform drift gives 1.7, noise 1.3, rest and
        plateaus 5 or more.
    min_contrast : float, default=10.0
        Plateau - rest must exceed this many times the signal's sample-to-sample noise.
    min_trial_s, min_pause_s : float, default=1.0, 0.2
        Shorter plateaus are dropped; plateaus closer than ``min_pause_s`` are joined.

    Returns
    -------
    trials, notes
    """
    from scipy.ndimage import uniform_filter1d

    notes: list[str] = []
    x = np.asarray(signal, dtype=float)
    if x.size < max(8, int(2 * min_trial_s * rate_hz)) or not np.isfinite(x).all():
        return [], [f"the {name} channel is too short (or not finite) to find contractions in"]
    smooth = uniform_filter1d(x, size=max(1, int(round(smooth_s * rate_hz))), mode="nearest")
    direction = 0.0
    if activity is not None and len(activity[0]) > 2:
        times = np.arange(x.size) / rate_hz
        envelope = np.interp(times, activity[0], activity[1])
        if np.std(envelope) > 0 and np.std(smooth) > 0:
            r = float(np.corrcoef(smooth, envelope)[0, 1])
            if abs(r) >= 0.2:
                direction = np.sign(r)
    if direction == 0.0:
        low, middle, high = np.percentile(smooth, [1, 50, 99])
        direction = 1.0 if high - middle >= middle - low else -1.0
        notes.append(f"the {name}'s contraction direction taken from its longer tail ({'+' if direction > 0 else '-'})")
    y = direction * smooth
    rest, plateau = (float(v) for v in np.percentile(y, [rest_percentile, plateau_percentile]))
    noise = 1.4826 * float(np.median(np.abs(np.diff(x) - np.median(np.diff(x))))) / np.sqrt(2)
    if not plateau - rest > min_contrast * max(noise, np.finfo(float).tiny):
        notes.append(f"the {name} channel shows no contraction (its range is {plateau - rest:.3g}, within "
                     f"{min_contrast:g} times its noise {noise:.3g})")
        return [], notes
    threshold = rest + threshold_fraction * (plateau - rest)
    above = y > threshold
    up, down = y[above], y[~above]
    separation = (up.mean() - down.mean()) / (up.std() + down.std() + np.finfo(float).tiny)
    if separation < min_separation:
        notes.append(f"the {name} channel has no rest baseline apart from its plateaus (separation "
                     f"{separation:.2f} < {min_separation:g}: a drift, or a hold without rest)")
        return [], notes
    runs = _runs(above)
    joined: list[list[int]] = []
    for first, last in runs:
        if joined and (first - joined[-1][1]) / rate_hz < min_pause_s:
            joined[-1][1] = last
        else:
            joined.append([first, last])
    spans = []
    for first, last in joined:
        length = (last - first + 1) / rate_hz
        if length < min_trial_s:
            notes.append(f"dropped a {length:.2f} s {name} plateau at {first / rate_hz:.2f} s (shorter than "
                         f"{min_trial_s:g} s)")
            continue
        spans.append((first / rate_hz, (last + 1) / rate_hz))
    if n_trials != "auto" and len(spans) > int(n_trials):
        keep = sorted(np.argsort([-(b - a) for a, b in spans], kind="stable")[: int(n_trials)])
        notes.append(f"{len(spans)} {name} plateaus, more than the {n_trials} trials asked for: the longest are kept")
        spans = [spans[i] for i in keep]
    trials = [Trial(i + 1, a, b, (a + b) / 2) for i, (a, b) in enumerate(spans)]
    return trials, notes


def _select_channels(recording, muscles):
    if muscles is None:
        return recording.emg
    recording.require_muscles(muscles)
    if list(muscles) == list(recording.muscles):  # every channel in order: what vstack gives (copied only if column-major)
        return np.ascontiguousarray(recording.emg)
    return np.vstack([recording.channel(m) for m in muscles])


def trials_from_events(events, *, name: str | None = None, end_name: str | None = None,
                       duration_s: float | None = None, source=None) -> list[Trial]:
    """Trials from event markers (e.g. a Spike2 event channel).

    Each event named ``name`` (all events if None) starts a trial; it ends at the next event named
    ``end_name`` if given, else ``duration_s`` seconds later (e.g. 5.0, the paper's contraction).
    ``events`` is a list of :class:`~synergysim.recording.Event` or a Recording (its ``events``).
    """
    where = source if source is not None else getattr(events, "source", None)
    events = list(getattr(events, "events", events))
    starts = sorted(e.time_s for e in events if name is None or e.name == name)
    if end_name is None and duration_s is None:
        raise InputError("duration_s", "give duration_s (seconds) or end_name to know where each trial ends")
    ends_available = sorted(e.time_s for e in events if end_name is not None and e.name == end_name)
    if not starts:
        raise InputError(where, f"no events{'' if name is None else f' named {name!r}'} to start trials")
    trials = []
    for i, start in enumerate(starts):
        if end_name is not None:
            later = [t for t in ends_available if t > start]
            if not later:
                raise InputError(where, f"trial starting at {start:g} s has no {end_name!r} event after it")
            end = later[0]
        else:
            end = start + float(duration_s)
        trials.append(Trial(i + 1, float(start), float(end), float((start + end) / 2)))
    return trials


def trials_from_table(table, *, recording: str | None = None, source=None) -> list[Trial]:
    """Trials from a table of times: a DataFrame, a CSV path, or (start_s, end_s) pairs.

    Columns ``start_s`` and ``end_s`` (seconds), optionally ``centre_s`` (default: the middle)
    and ``recording``: with ``recording`` given (a recording id or path), only the rows whose
    ``recording`` is that id, its file name, or a trailing part of its path are used.
    """
    import pandas as pd

    where = source
    if isinstance(table, (str, Path)):
        where = table
        try:
            table = pd.read_csv(table)
        except (OSError, ValueError) as error:
            raise InputError(where, f"cannot read the trial table: {error}") from None
    if not isinstance(table, pd.DataFrame):
        rows = [tuple(row) for row in table]
        if any(len(row) < 2 for row in rows):
            raise InputError(where, "each trial needs a start and an end time")
        table = pd.DataFrame([row[:2] for row in rows], columns=["start_s", "end_s"])
    missing = [c for c in ("start_s", "end_s") if c not in table.columns]
    if missing:
        have = ", ".join(map(str, table.columns))
        raise InputError(where, f"trial table lacks column(s) {', '.join(missing)} (have {have})")
    if recording is not None and "recording" in table.columns:
        target = Path(str(recording)).as_posix()
        def same(value) -> bool:
            value = Path(str(value)).as_posix()
            return value == target or target.endswith("/" + value.lstrip("/"))
        table = table[[same(v) for v in table["recording"]]]
        if table.empty:
            return []
    table = table.copy()
    for column in [c for c in ("start_s", "end_s", "centre_s") if c in table.columns]:
        values = pd.to_numeric(table[column], errors="coerce")
        bad = values.isna() if column != "centre_s" else values.isna() & table[column].notna()
        bad |= ~np.isfinite(values.fillna(0.0))
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(where, f"column {column} of the trial table has a missing or non-numeric time "
                             f"{table[column].iloc[row]!r} (row {row + 1})")
        table[column] = values
    trials = []
    for i, row in enumerate(table.sort_values("start_s").itertuples(index=False)):
        start, end = float(row.start_s), float(row.end_s)
        if not end > start:
            raise InputError(where, f"trial {i + 1} ends ({end:g} s) before it starts ({start:g} s)")
        centre = float(getattr(row, "centre_s", (start + end) / 2))
        trials.append(Trial(i + 1, start, end, centre if np.isfinite(centre) else (start + end) / 2))
    return trials
