"""From raw recordings to one activation per muscle per trial, by either pipeline.

``method="paper"`` (Feldotto et al. 2022, Sec. 4.1): trials localised (or given), the cut-off found
on the spectrum averaged over the study's trials, the frequency-weighted amplitude per muscle and
trial, normalised to the subject's RF reference (``reference_muscle``: another muscle when RF was
not recorded) and clipped to [0, 1] (``clip=False``: rescaled instead, see
:mod:`synergysim.emg.normalise`); how many were clipped is reported per muscle.

``method="standard"`` (SENIAM): linear envelope (DC removal, 20-450 Hz band-pass, rectification,
6 Hz low-pass), its RMS over a window centred on each trial, normalised per muscle to the maximum
over the subject's trials (or to a given MVC).

Both give the same long table (one row per recording, trial and muscle).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from synergysim.emg.features import frequency_weighted_amplitude, frequency_weighted_curve, moving_rms, window_rms
from synergysim.emg.filters import SENIAM_BAND_HZ, ENVELOPE_CUTOFF_HZ, band_edges, linear_envelope, remove_dc
from synergysim.emg.normalise import clipping_summary, normalise_table
from synergysim.emg.quality import recording_quality
from synergysim.emg.spectrum import (CutoffResult, amplitude_spectrum, cutoff_frequency, mean_of_spectrum_sums,
                                     spectra_sum)
from synergysim.emg.trials import PAPER_N_TRIALS, Localisation, Trial, locate_recording_activity
from synergysim.errors import InputError, check_option
from synergysim.task import knee_task

METHODS = ("paper", "standard")
#: Fewest samples a trial may hold (for its spectrum or its RMS).
MIN_TRIAL_SAMPLES = 8

#: Columns of :attr:`ActivationResult.table`, in order.
TABLE_COLUMNS = ["recording", "subject", "knee_angle_deg", "position", "trial", "start_s", "end_s", "centre_s",
                 "muscle", "feature", "reference", "ratio", "activation", "clipped", "rescale", "flag", "method"]


@dataclass
class ActivationResult:
    """What :func:`compute_activations` found.

    ``table`` the long activation table (see :data:`TABLE_COLUMNS`; ``flag`` is the channel's
    quality flag, ``ratio`` the feature over its reference (may exceed 1), ``activation`` in [0, 1]
    (NaN for a flat channel), ``clipped`` whether the ratio was cut to 1, ``rescale`` the factor of
    ``clip=False``); ``clipping`` per muscle the number and share of clipped activations
    (:func:`~synergysim.emg.normalise.clipping_summary`); ``cutoff_hz`` (paper method,
    else None) and ``cutoff`` (the :class:`~synergysim.emg.spectrum.CutoffResult`); ``trials``
    recording id -> list of :class:`~synergysim.emg.trials.Trial`; ``quality`` one row per
    recording and channel (recording, muscle, std_v, clipped_fraction, flat, clipped, flag);
    ``localisations`` recording id -> :class:`~synergysim.emg.trials.Localisation` (when
    localised); ``notes`` what was skipped, merged or clipped, in words.
    """

    table: pd.DataFrame
    method: str
    cutoff_hz: float | None
    trials: dict[str, list[Trial]]
    quality: pd.DataFrame
    cutoff: CutoffResult | None = None
    localisations: dict[str, Localisation] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    params: dict = field(default_factory=dict)
    clipping: pd.DataFrame | None = None

    def methods_text(self) -> str:
        """A methods paragraph for the options used (for a report)."""
        p = self.params
        localised = "given by the user" if not self.localisations else (
            "localised as in Feldotto et al. (2022): per-muscle spectrograms summed into one activity "
            "spectrogram and over frequency into an activity curve, thresholded between its noise floor and "
            "activity level, and the activity events clustered by K-means "
            f"(k = {p['n_trials']})")
        if self.method == "paper":
            body = (f"The cut-off frequency ({self.cutoff_hz:.0f} Hz) was found by the paper's heuristic on the "
                    "amplitude spectrum averaged over all trials (a binomial envelope fitted to the amplitude "
                    "histogram; the first outlier beyond one standard deviation sets the amplitude threshold). "
                    f"Each muscle's activation in a trial is the frequency-weighted amplitude sum from "
                    f"{p['low_hz']:g} Hz to the cut-off")
        else:
            low, high = p["band_hz"]
            window = "over the trial" if p["window_s"] is None else f"over {p['window_s']:g} s centred on the trial"
            body = ("EMG was processed as recommended by SENIAM (Hermens et al. 2000): DC offset removed, "
                    f"band-pass filtered {low:g}-{high:g} Hz (Butterworth, order {p['order']}, zero lag), full-wave "
                    f"rectified and low-pass filtered at {p['envelope_hz']:g} Hz (linear envelope); each muscle's "
                    f"activation in a trial is the RMS of the envelope {window}")
        if p["scope"] == "trial":
            norm = "scaled per trial so that its most active muscle is 1"
        elif p["reference_muscle"]:
            norm = f"normalised to the {p['reference_muscle']} feature of the {p['scope']}'s strongest trial"
        else:
            norm = f"normalised to each muscle's maximum over the {p['scope']}'s trials (or its MVC)"
        if p.get("clip", True):
            clipped = self.clipping["n_clipped"].sum() if self.clipping is not None else 0
            total = self.clipping["n"].sum() if self.clipping is not None else 0
            ending = f"and clipped to [0, 1] ({clipped} of {total} activations were above 1)"
        else:
            ending = ("and, where a subject's largest ratio exceeded 1, all its activations were divided by that "
                      "ratio (none clipped)")
        return f"Trials were {localised}. {body}, {norm}, {ending}."


def recording_id(recording, index: int) -> str:
    """The id of a recording in result tables: its source path (with ``[sheet]`` for one sheet of a
    workbook of several), or a label built from its condition."""
    if recording.source is not None:
        sheet = recording.metadata.get("sheet")
        if sheet is not None and recording.metadata.get("n_sheets", 1) > 1:
            return f"{recording.source}[{sheet}]"
        return str(recording.source)
    parts = [recording.position, recording.subject,
             None if recording.knee_angle_deg is None else f"{recording.knee_angle_deg:g}deg"]
    label = "/".join(str(p) for p in parts if p is not None)
    return label or f"recording{index + 1}"


def _as_recordings(recordings):
    from synergysim.recording import Recording, Study

    if isinstance(recordings, Recording):
        return [recordings]
    if isinstance(recordings, Study):
        return list(recordings.recordings)
    recordings = list(recordings)
    if not all(isinstance(r, Recording) for r in recordings):
        raise InputError("recordings", "expected a Study, a Recording or a list of Recordings")
    return recordings


def _trial_samples(trial: Trial, rate_hz: float, n_samples: int) -> tuple[int, int]:
    first = max(0, int(round(trial.start_s * rate_hz)))
    last = min(n_samples, int(round(trial.end_s * rate_hz)))
    return first, last


def compute_activations(
    recordings,
    *,
    method: str = "paper",
    n_trials: int | str = PAPER_N_TRIALS,
    trials: dict | list | None = None,
    muscles=None,
    cutoff_hz: float | None = None,
    low_hz: float = 20.0,
    n_bins: int = 50,
    n_sd: float = 1.0,
    reference_muscle: str | None = "default",
    clip: bool = True,
    scope: str = "subject",
    mvc=None,
    band_hz: tuple[float, float] = SENIAM_BAND_HZ,
    envelope_hz: float = ENVELOPE_CUTOFF_HZ,
    order: int = 4,
    window_s: float | None = None,
    localisation: dict | None = None,
    quality: dict | None = None,
    task=None,
) -> ActivationResult:
    """Activations per muscle per trial of a study (or of recordings), by the paper's or the standard method.

    The work is done recording by recording (:func:`recording_activity`: quality, trials, the
    spectrum's share and the features) and then over the study (:func:`combine_activities`: the
    cut-off, the features at it, the normalisation), so a study need not hold its signals at once.

    Parameters
    ----------
    recordings : Study, Recording or list of Recording
    method : {"paper", "standard"}, default="paper"
    n_trials : int or "auto", default=6
        Trials to localise per recording (see :func:`~synergysim.emg.trials.locate_activity`).
    trials : dict, optional
        Given trials instead of localisation: recording id (see :func:`recording_id`) -> list of
        Trial (from :func:`~synergysim.emg.trials.trials_from_events` or
        :func:`~synergysim.emg.trials.trials_from_table`); a plain list for a single recording.
        Recordings not in the dict are localised.
    muscles : sequence of str, optional
        Muscles to analyse (default: every recorded channel).
    cutoff_hz : float, optional
        Paper method: a given cut-off instead of the study's heuristic cut-off.
    low_hz, n_bins, n_sd
        Paper method: lowest frequency of the feature and the cut-off heuristic's settings.
    reference_muscle : str or None, default the task's reference for the paper (RF for the knee), None for the standard method
        Muscle whose reference normalises all (None: each muscle its own); for the paper's method
        without RF, another muscle (e.g. "VL"). An InputError naming ``reference_muscle`` when it
        was not recorded.
    clip : bool, default=True
        Ratios above 1 clipped to 1 (and counted), or ``False``: each normalisation group whose
        largest ratio exceeds 1 divided by it (see :mod:`synergysim.emg.normalise`).
    scope : {"subject", "recording", "trial"}, default="subject"
        Over which trials the reference is the maximum; "trial" is per-trial scaling.
    mvc : Recording, dict of subject -> Recording, or dict of values, optional
        Given references. A Recording (standard method): the maximum moving RMS (``window_s``)
        of its envelope per muscle. Values: ``{muscle: feature}`` or ``{subject: {muscle: feature}}``.
    band_hz, envelope_hz, order, window_s
        Standard method: band-pass edges (Hz), envelope low-pass (Hz), Butterworth order, and the
        RMS window (s) centred on each trial; default None: the trial's whole span (the most
        samples, so the least estimation noise). An MVC recording uses a moving window of
        ``window_s`` (1 s if None).
    localisation : dict, optional
        Keywords for :func:`~synergysim.emg.trials.locate_activity`.
    quality : dict, optional
        Keywords for :func:`~synergysim.emg.quality.channel_quality`.
    task : synergysim.task.Task, optional
        The study's task, whose ``reference_channel`` is the paper's reference (default the
        knee's: RF).

    Returns
    -------
    ActivationResult
    """
    options = activation_options(
        method=method, n_trials=n_trials, muscles=muscles, cutoff_hz=cutoff_hz, low_hz=low_hz, n_bins=n_bins, n_sd=n_sd,
        reference_muscle=reference_muscle, clip=clip, scope=scope, mvc=mvc, band_hz=band_hz, envelope_hz=envelope_hz,
        order=order, window_s=window_s, localisation=localisation, quality=quality, task=task)
    unread = list(getattr(recordings, "failures", None) or [])  # a Study's files that could not be read
    study_root = recordings
    recordings = _as_recordings(recordings)
    if not recordings:
        raise InputError("recordings", "no recordings to analyse")
    if isinstance(trials, list):
        if len(recordings) != 1:
            raise InputError("trials", "a list of trials fits one recording; give a dict recording id -> trials")
        trials = {recording_id(recordings[0], 0): trials}
    trials = dict(trials or {})
    parts = []
    ids_seen: dict[str, int] = {}
    for index, recording in enumerate(recordings):
        rid = recording_id(recording, index)
        if rid in ids_seen:
            ids_seen[rid] += 1
            rid = f"{rid}#{ids_seen[rid]}"
        else:
            ids_seen[rid] = 1
        parts.append(recording_activity(recording, rid, options, trials=trials.get(rid)))
    notes = [f"{source}: not read ({reason}); it adds no rows" for source, reason in unread]
    where = getattr(study_root, "root", None) or "recordings"
    return combine_activities(parts, options, notes=notes, where=where)


#: Options of :func:`compute_activations` besides the recordings and the trials.
ACTIVATION_OPTIONS = ("method", "n_trials", "muscles", "cutoff_hz", "low_hz", "n_bins", "n_sd", "reference_muscle",
                      "clip", "scope", "mvc", "band_hz", "envelope_hz", "order", "window_s", "localisation", "quality",
                      "task")


def activation_options(**options) -> dict:
    """The options of :func:`compute_activations` checked and completed with its defaults (the
    ``reference_muscle`` default resolved by method, a muscle name made canonical): what
    :func:`recording_activity` and :func:`combine_activities` take. InputError naming an unknown
    or unusable option."""
    unknown = sorted(set(options) - set(ACTIVATION_OPTIONS))
    if unknown:
        raise InputError(unknown[0], f"not an option of the activations (options: {', '.join(ACTIVATION_OPTIONS)})")
    values = {"method": "paper", "n_trials": PAPER_N_TRIALS, "muscles": None, "cutoff_hz": None, "low_hz": 20.0,
              "n_bins": 50, "n_sd": 1.0, "reference_muscle": "default", "clip": True, "scope": "subject", "mvc": None,
              "band_hz": SENIAM_BAND_HZ, "envelope_hz": ENVELOPE_CUTOFF_HZ, "order": 4, "window_s": None,
              "localisation": None, "quality": None, "task": None, **options}
    check_option("method", values["method"], METHODS)
    check_option("scope", values["scope"], ("subject", "recording", "trial"))
    reference = values["reference_muscle"]
    task = values.pop("task") or knee_task()
    if reference == "default":  # the paper's reference is the task's: RF for the knee (Feldotto et al. 2022)
        reference = task.reference_channel if values["method"] == "paper" else None
    elif reference is not None:
        from synergysim.recording import canonical_muscle_name

        if not isinstance(reference, str) or not reference.strip():
            raise InputError("reference_muscle", f"expected a muscle name or None, got {reference!r}")
        reference = canonical_muscle_name(reference) or reference.strip()
    values["reference_muscle"] = reference
    if not isinstance(values["clip"], (bool, np.bool_)):
        raise InputError("clip", f"expected True or False, got {values['clip']!r}")
    return values


@dataclass
class RecordingActivity:
    """One recording's share of :func:`compute_activations`, without its signals (small, picklable).

    ``rid`` its id in the tables; ``subject``, ``knee_angle_deg``, ``position``; ``muscles`` the
    channels analysed; ``trials`` (given or localised); ``flags`` muscle -> quality flag and
    ``quality`` its rows of the quality table; ``notes`` (warnings, flags, localisation);
    ``localisation`` (None when the trials were given, or dropped); ``rate_hz``; ``spectrum`` its
    share of the averaged spectrum (:func:`~synergysim.emg.spectrum.spectrum_sum`; paper method
    without a given cut-off); ``features`` (trial, muscle) -> feature when known here (a given
    cut-off, the standard method), else ``curves`` trial -> (muscles, cut-offs) the paper's
    feature at every whole-Hz cut-off (:func:`~synergysim.emg.features.frequency_weighted_curve`);
    ``advice`` why it has no trial and what to do (when it has none).
    """

    rid: str
    subject: str | None
    knee_angle_deg: float | None
    position: str | None
    muscles: list[str]
    trials: list[Trial]
    flags: dict[str, str]
    quality: pd.DataFrame
    notes: list[str]
    rate_hz: float
    localisation: Localisation | None = None
    spectrum: tuple | None = None
    features: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)
    advice: str | None = None


def recording_activity(recording, rid: str, options: dict, *, trials=None) -> RecordingActivity:
    """The per-recording part of :func:`compute_activations` (``options`` from
    :func:`activation_options`; ``trials`` the given trials, else localised): the channels' quality,
    the trials, and the features or what gives them once the study's cut-off is known.

    InputError (naming the recording) for a muscle not recorded or a given trial outside it.
    """
    method, low_hz = options["method"], float(options["low_hz"])
    used = list(recording.muscles if options["muscles"] is None else options["muscles"])
    recording.require_muscles(used)
    notes = [f"{rid}: warning: {text}" for text in recording.warnings]
    quality = recording_quality(recording, **(options["quality"] or {}))
    quality.insert(0, "recording", rid)
    flag_of = dict(zip(quality["muscle"], quality["flag"]))
    for muscle in used:
        if flag_of[muscle] != "ok":
            notes.append(f"{rid}: channel {muscle} is {flag_of[muscle]}")
    found = None
    if trials is not None:
        rec_trials = list(trials)
        for trial in rec_trials:
            if trial.start_s >= recording.duration_s or trial.end_s <= 0:
                raise InputError(rid, f"given trial {trial.index} ({trial.start_s:g}-{trial.end_s:g} s) lies outside the "
                                      f"{recording.duration_s:g} s recording")
            first, last = _trial_samples(trial, recording.rate_hz, recording.n_samples)
            if last - first < MIN_TRIAL_SAMPLES:
                raise InputError(rid, f"given trial {trial.index} ({trial.start_s:g}-{trial.end_s:g} s) holds "
                                      f"{last - first} samples, fewer than the {MIN_TRIAL_SAMPLES} a spectrum or "
                                      "an RMS needs")
    else:
        good = [m for m in used if flag_of[m] != "flat"]
        if not good:
            notes.append(f"{rid}: every channel is flat; no trials")
            rec_trials = []
        else:
            found = locate_recording_activity(recording, n_trials=options["n_trials"], muscles=good,
                                              **(options["localisation"] or {}))
            rec_trials = found.trials
            notes.extend(f"{rid}: {note}" for note in found.notes)
    activity = RecordingActivity(rid, recording.subject, recording.knee_angle_deg, recording.position, used,
                                 list(rec_trials), flag_of, quality, notes, float(recording.rate_hz), found)
    if not rec_trials:
        notes.append(f"{rid}: no trials found; the recording adds no rows")
        activity.advice = _no_trial_advice(recording, found, given=trials is not None)
        return activity
    rate = recording.rate_hz
    if method == "paper":
        emg = remove_dc(np.ascontiguousarray(recording.emg) if used == list(recording.muscles) else
                        np.vstack([recording.channel(m) for m in used]))  # (the same array, C order)
        spectra = []  # each trial's spectra of its usable channels, for the study's average spectrum
        usable = np.array([flag_of[muscle] != "flat" for muscle in used])
        for trial in rec_trials:
            first, last = _trial_samples(trial, rate, recording.n_samples)
            part = emg[:, first:last]
            if options["cutoff_hz"] is not None:
                values = frequency_weighted_amplitude(part, rate, cutoff_hz=options["cutoff_hz"], low_hz=low_hz)
                activity.features.update({(trial.index, m): float(v) for m, v in zip(used, values)})
            else:
                # one spectrum per channel and trial, for its feature curve and the average spectrum
                # alike (a row of the trial's spectra is the channel's own spectrum, bit for bit:
                # tests/emg/test_streamed_activations.py)
                freqs, amplitude = amplitude_spectrum(part, rate)
                activity.curves[trial.index] = frequency_weighted_curve(part, rate, low_hz=low_hz,
                                                                        spectrum=(freqs, amplitude))[1]
                if last - first >= MIN_TRIAL_SAMPLES:
                    spectra.append((freqs, amplitude[usable]))
        if options["cutoff_hz"] is None:
            activity.spectrum = spectra_sum(spectra, rate)
    else:
        low, high, note = band_edges(rate, *options["band_hz"])
        if note:
            notes.append(f"{rid}: {note}")
        envelope = linear_envelope(np.vstack([recording.channel(m) for m in used]), rate, band_hz=(low, high),
                                   envelope_hz=options["envelope_hz"], order=options["order"])
        for trial in rec_trials:
            values = window_rms(envelope, rate, start_s=trial.start_s, end_s=trial.end_s, window_s=options["window_s"])
            activity.features.update({(trial.index, m): float(v) for m, v in zip(used, values)})
    return activity


def activation_cutoff(parts, options: dict, *, where="recordings") -> CutoffResult | None:
    """The paper's study-wide cut-off (:func:`~synergysim.emg.spectrum.cutoff_frequency` of the
    spectrum averaged over every trial segment of ``parts``, the recordings'
    :class:`RecordingActivity`), or None when the options need none (a given cut-off, the standard
    method). InputError when no trial holds a usable channel or no recording gave a trial."""
    parts = list(parts)
    if options["method"] != "paper" or options["cutoff_hz"] is not None:
        return None
    _check_some_trial(parts, where)
    sums = [part.spectrum for part in parts if part.spectrum is not None]
    if not any(n for _, _, n in sums):
        where_ = parts[0].rid if len(parts) == 1 else where
        raise InputError(where_, "no trial holds a usable (not flat) channel, so no cut-off frequency can be computed")
    freqs, amplitude = mean_of_spectrum_sums(sums)
    low_hz = float(options["low_hz"])
    cutoff = cutoff_frequency(freqs, amplitude, n_bins=options["n_bins"], n_sd=options["n_sd"], low_hz=low_hz)
    if not cutoff.cutoff_hz > low_hz:  # as frequency_weighted_amplitude says of a given cut-off
        raise InputError("cutoff_hz", f"cut-off {cutoff.cutoff_hz} Hz must be above the low edge {low_hz} Hz")
    return cutoff


def features_at_cutoff(part: RecordingActivity, cutoff_hz: float) -> RecordingActivity:
    """A copy of ``part`` with each trial's features taken at ``cutoff_hz`` (a whole Hz, the
    grid :func:`activation_cutoff` chooses on) from its curves, and the curves dropped."""
    import dataclasses

    column = int(round(cutoff_hz))
    features = dict(part.features)
    for trial_index, curve in part.curves.items():
        features.update({(trial_index, m): float(v) for m, v in zip(part.muscles, curve[:, column])})
    return dataclasses.replace(part, features=features, curves={})


def _check_some_trial(parts, where) -> None:
    """InputError (why and what to do) when no recording of ``parts`` gave a trial."""
    if not any(part.trials for part in parts):
        first = parts[0]
        if len(parts) == 1:
            raise InputError(first.rid, first.advice)
        raise InputError(where, f"none of the {len(parts)} recordings gave a trial (the first, {first.rid}: {first.advice})")


def combine_activities(parts, options: dict, *, notes=(), where="recordings", cutoff: CutoffResult | None = None
                       ) -> ActivationResult:
    """The study-wide part of :func:`compute_activations` from every recording's
    :class:`RecordingActivity` (in the tables' order): the paper's cut-off on the spectrum averaged
    over all trial segments (or ``cutoff``, :func:`activation_cutoff` of these parts, when the
    parts already hold their features at it: :func:`features_at_cutoff`), each trial's features at
    it, and the normalisation per subject (or ``scope``). ``notes`` come first in the result's
    notes; ``where`` names the study in errors.
    """
    parts = list(parts)
    method, reference_muscle, scope, clip = options["method"], options["reference_muscle"], options["scope"], options["clip"]
    low_hz = float(options["low_hz"])
    notes = list(notes)
    for part in parts:
        notes.extend(part.notes)
    _check_some_trial(parts, where)
    cutoff_hz = options["cutoff_hz"]
    if method == "paper" and cutoff_hz is None:
        cutoff = activation_cutoff(parts, options, where=where) if cutoff is None else cutoff
        cutoff_hz = cutoff.cutoff_hz
        if cutoff.note:
            notes.append(f"cut-off: {cutoff.note}")
        parts = [features_at_cutoff(part, cutoff_hz) if part.curves else part for part in parts]
    rows = []
    for part in parts:
        for trial in part.trials:
            for muscle in part.muscles:
                rows.append({
                    "recording": part.rid, "subject": part.subject, "knee_angle_deg": part.knee_angle_deg,
                    "position": part.position, "trial": trial.index, "start_s": trial.start_s,
                    "end_s": trial.end_s, "centre_s": trial.centre_s, "muscle": muscle,
                    "feature": np.nan if part.flags[muscle] == "flat" else part.features[(trial.index, muscle)],
                    "flag": part.flags[muscle],
                })
    table = pd.DataFrame(rows, columns=[c for c in TABLE_COLUMNS if c not in ("reference", "activation", "method")])
    mvc = options["mvc"]
    references = _mvc_references(mvc, method=method, band_hz=options["band_hz"], envelope_hz=options["envelope_hz"],
                                 order=options["order"], window_s=options["window_s"], muscles=options["muscles"])
    if reference_muscle is not None and mvc is None and scope != "trial" and reference_muscle not in set(table["muscle"]):
        recorded = ", ".join(dict.fromkeys(table["muscle"]))
        raise InputError("reference_muscle", f"the reference muscle {reference_muscle} was not recorded (muscles: "
                         f"{recorded}); choose one of them with reference_muscle= (--reference)")
    table = normalise_table(table, reference_muscle=reference_muscle, scope=scope, mvc=references, clip=clip,
                            on_missing="nan")
    unreferenced = table[table["reference"].isna() & table["feature"].notna()]
    for rid in dict.fromkeys(unreferenced["recording"]):
        notes.append(f"{rid}: no usable reference ({reference_muscle or 'the muscle'} flat in all the subject's "
                     "trials?); its activations are NaN")
    for rid in sorted({part.rid for part in parts if part.subject is None}):
        notes.append(f"{rid}: no subject: normalised on its own (its own subject)")
    clipping = clipping_summary(table)
    against = f"its ratio to {reference_muscle}" if reference_muscle else "its ratio to its reference"
    for row in clipping.itertuples(index=False):
        if row.n_clipped:
            notes.append(f"{row.muscle}: {row.n_clipped} of {row.n} activations ({100 * row.share_clipped:.1f} %) "
                         f"clipped to 1 ({against} above 1, the largest {row.max_ratio:.2f}); clip=False "
                         "(--no-clip) rescales instead")
    if not clip:
        from synergysim.emg.normalise import subject_groups

        groups = subject_groups(table) if scope == "subject" or mvc is not None else table["recording"]
        for group, part in table[table["rescale"] < 1].groupby(groups[table["rescale"] < 1], sort=False):
            largest = part.loc[part["ratio"].idxmax()]
            notes.append(f"{group}: activations divided by {1 / float(part['rescale'].iloc[0]):.3g}, its largest "
                         f"ratio ({largest['muscle']} in {largest['recording']} trial {int(largest['trial'])}), "
                         "so none is clipped")
    table["method"] = method
    table = table[TABLE_COLUMNS]
    quality_table = pd.concat([part.quality for part in parts], ignore_index=True)
    params = {"method": method, "n_trials": options["n_trials"], "cutoff_hz": cutoff_hz, "low_hz": low_hz,
              "reference_muscle": reference_muscle, "clip": bool(clip), "scope": scope,
              "band_hz": tuple(options["band_hz"]), "envelope_hz": options["envelope_hz"], "order": options["order"],
              "window_s": options["window_s"]}
    localisations = {part.rid: part.localisation for part in parts if part.localisation is not None}
    return ActivationResult(table, method, cutoff_hz if method == "paper" else None,
                            {part.rid: part.trials for part in parts}, quality_table, cutoff, localisations, notes,
                            params, clipping)


def _no_trial_advice(recording, found, *, given: bool) -> str:
    """Why a recording gave no trial and what to do (``--times`` / ``--event``)."""
    from synergysim.emg.trials import no_trial_advice

    if given:
        return ("no trial found: the given trials (trials=, --times, --event) hold none for this recording; "
                "check the table's recording column or the event name")
    if found is not None and found.notes and found.notes[-1].startswith("no trial found"):
        return found.notes[-1]
    if found is not None:
        return no_trial_advice(recording, found)
    return ("no trial found: every channel is flat. Give the trials: --times trials.csv (start_s, end_s) or "
            "--event NAME (trials= in Python)")


def _mvc_references(mvc, *, method, band_hz, envelope_hz, order, window_s, muscles):
    """Turn ``mvc`` into {muscle: value} or {subject: {muscle: value}} (or None)."""
    from synergysim.recording import Recording

    if mvc is None:
        return None

    def from_recording(rec):
        if method != "standard":
            raise InputError("mvc", "an MVC recording is for method='standard'; for the paper method give reference values")
        used = list(rec.muscles if muscles is None else muscles)
        rec.require_muscles(used)
        low, high, _ = band_edges(rec.rate_hz, *band_hz)
        envelope = linear_envelope(np.vstack([rec.channel(m) for m in used]), rec.rate_hz, band_hz=(low, high),
                                   envelope_hz=envelope_hz, order=order)
        peak = moving_rms(envelope, rec.rate_hz, window_s=window_s or 1.0).max(axis=1)
        return dict(zip(used, map(float, peak)))

    if isinstance(mvc, Recording):
        return from_recording(mvc)
    if isinstance(mvc, dict):
        return {key: from_recording(value) if isinstance(value, Recording) else value for key, value in mvc.items()}
    raise InputError("mvc", "expected a Recording, a dict of subject -> Recording, or reference values")
