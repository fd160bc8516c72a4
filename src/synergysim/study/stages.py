"""The units of work of a study run, as plain functions of picklable arguments.

The science lives elsewhere (:mod:`synergysim.io`, :mod:`synergysim.emg`,
:mod:`synergysim.synergies`, :mod:`synergysim.model`, :mod:`synergysim.protocol`,
:mod:`synergysim.evolve`); these functions only call it with the configured options and turn the
answers into rows of tidy tables. Unit functions run on Dask workers as well as in-process, so
they take paths and plain values, import what they need, and return plain dicts.

Units and what they depend on:

- **recording unit** (per input file): read (every sheet of a workbook is a recording of its own,
  ``file.xlsx[Sheet]``), place it in the study (subject, angle, position), localise the trials,
  keep the localisation figure's data, and take the recording's share of the activations (its channels'
  quality, its share of the averaged spectrum, each trial's features or what gives them at any
  cut-off: :func:`synergysim.emg.activations.recording_activity`); depends on the file's bytes and
  the ``reading``, ``trials``, ``activations`` sections. The signal is read once and not kept.
- **activations** (study level): the paper's cut-off frequency is study-wide (the spectrum averaged
  over all recordings) and normalisation is per subject across recordings, so the activations of
  all trials are combined from the recording units' shares (no signal is read again).
- **model** (study level): what the knee model is and which EMG channels drive its muscles, for
  provenance; depends on the ``model`` section (and the model and muscle-map files it names).
- **trial unit** (per trial): knee torque of the natural activations, the trial as OpenSim files,
  and the evolved patterns that reproduce the torque; depends on the trial's activations and the
  ``model``, ``torque``, ``evolve`` sections.
- **leg** (study level): the geometry of the leg at the strongest trial, which the report draws;
  depends on that trial and the ``model`` section.
"""

from __future__ import annotations

import time
import zlib
from pathlib import Path

import numpy as np

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES

#: The ``torque_muscles`` row of the joint's undriven muscles (passive force only; e.g. the whole
#: knee's sartorius, gracilis and tensor fasciae latae), so a trial's rows sum to its torque.
PASSIVE_ROW = "passive"

#: Bumped when a unit's output changes meaning, so old cache entries are not reused.
UNIT_VERSION = "7"  # 5: the cache holds data, not pickles (issue 20); 6: the built-in knee is gait2392's whole knee (issue 18); 7: the activity spectrogram zero-pads to a fast FFT length (issue 22)


def _options(section: dict, *drop: str) -> dict:
    """Config options as keyword arguments: lists back to tuples, unset (None) options left out."""
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in section.items() if k not in drop and v is not None}


def recording_extensions() -> tuple[str, ...]:
    """File name endings the readers know (``.csv``, ``.smr``, ``.c3d``, ``.edf``, ...)."""
    from synergysim.io import RECORDING_EXTENSIONS

    return tuple(RECORDING_EXTENSIONS)


def find_recordings(root: Path) -> list[Path]:
    """The recording files of a study folder (sorted; hidden files and the ground truth skipped)."""
    return find_study_entries(root)[0]


def find_study_entries(root: Path) -> tuple[list[Path], list[tuple[str, str]]]:
    """The recording files of a study folder and its odd entries, ``(path relative to the study,
    reason)``: links leaving it, dangling links, loops, devices, folders that cannot be listed
    (:func:`synergysim.io.study.study_entries`); each becomes a failure row of the run."""
    from synergysim.io.study import study_entries

    root = Path(root)
    files, odd = study_entries(root)
    rows = []
    for path, reason in odd:
        try:
            where = Path(path).relative_to(root).as_posix()
        except ValueError:
            where = str(path)
        rows.append((where, reason))
    return files, rows


#: Suffixes of a file given as ``[reading] subjects`` (``--subject``): a table of file -> subject.
SUBJECT_TABLE_SUFFIXES = (".csv", ".tsv", ".toml")


def subjects_option(value):
    """The ``[reading] subjects`` option as :func:`synergysim.io.study.place_recording` takes it.

    ``None`` (each file's subject from its path or the file itself), one subject name for every
    recording, a table ``{file: subject}`` (the file's path in the study, with or without the
    extension, or its name; ``"file.xlsx[Sheet]"`` for one sheet), or the path of such a table: a
    CSV/TSV with the columns ``file`` and ``subject``, or a TOML file of ``file = "subject"`` lines
    (or a ``[subjects]`` table). A table file is read here, so the run's configuration (and its
    cache keys) hold the grouping itself. InputError naming the option or the file otherwise.
    """
    where = "[reading] subjects"
    if value is None:
        return None
    if isinstance(value, dict):
        table = {}
        for key, subject in value.items():
            if not isinstance(subject, str) or not subject.strip() or not str(key).strip():
                raise InputError(where, f"expected file = \"subject\" entries, got {key!r} = {subject!r}")
            table[str(key).strip()] = subject.strip()
        return table
    if not isinstance(value, str) or not value.strip():
        raise InputError(where, f"expected a subject name, a table file -> subject or the path of one, got {value!r}")
    text = value.strip()
    if Path(text).suffix.lower() not in SUBJECT_TABLE_SUFFIXES:
        return text
    return subjects_option(_subject_table(Path(text)))


def _subject_table(path: Path) -> dict:
    """The ``{file: subject}`` table of a CSV/TSV (columns file, subject) or TOML file."""
    import tomllib

    import pandas as pd

    if not path.is_file():
        raise InputError(path, "no such subject table (a CSV with the columns file and subject, or a TOML file of "
                               "file = \"subject\" lines)")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"cannot read the subject table: {getattr(error, 'strerror', None) or error}") from None
    if path.suffix.lower() == ".toml":
        try:
            document = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise InputError(path, f"not valid TOML: {error}") from None
        table = document.get("subjects", document)
        if not isinstance(table, dict) or not table or not all(isinstance(v, str) for v in table.values()):
            raise InputError(path, 'expected file = "subject" lines (or a [subjects] table of them)')
        return table
    import io

    try:
        frame = pd.read_csv(io.StringIO(text), sep="," if path.suffix.lower() == ".csv" else "\t",
                            dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as error:  # pandas' words -> ours, the file named
        raise InputError(path, f"not a readable table ({type(error).__name__})") from None
    frame.columns = [str(c).strip().lower() for c in frame.columns]
    if not {"file", "subject"} <= set(frame.columns):
        raise InputError(path, f"the subject table needs the columns file and subject (it has {', '.join(frame.columns)})")
    if frame.empty:
        raise InputError(path, "the subject table has no rows")
    for line, (file, subject) in enumerate(zip(frame["file"], frame["subject"]), start=2):
        if not file.strip() or not subject.strip():
            raise InputError(path, f"line {line}: a file and a subject are both needed")
    duplicated = frame["file"].str.strip().duplicated()
    if duplicated.any():
        raise InputError(path, f"file {frame['file'][duplicated].iloc[0].strip()!r} is given twice")
    return {f.strip(): s.strip() for f, s in zip(frame["file"], frame["subject"])}


def reading_options(reading: dict) -> dict:
    """The ``[reading]`` options :func:`synergysim.io.read` takes (``subjects`` is the study's)."""
    return _options(reading, "subjects")


def read_recording(path: Path, root: Path, reading: dict, *, sheet=None):
    """Read one study file (``sheet``: one sheet of a workbook) and place it in the study
    (:func:`synergysim.io.study.place_recording`): the subject from ``[reading] subjects``, the
    path's participant folder, the file itself, or its own (with a warning); the knee angle and
    position from its path, else the file's (an InputError when the file name's angle disagrees
    with the folder's, or when nothing gives the angle)."""
    from synergysim.io import read
    from synergysim.io.study import place_recording

    path, root = Path(path), Path(root)
    options = reading_options(reading)
    if sheet is not None:
        options["sheet"] = sheet
    return place_recording(read(path, **options), path, root, subjects=reading.get("subjects"))


def read_study_file(path: Path, root: Path, reading: dict) -> list[tuple[str, object]]:
    """Every recording of one study file, placed: ``[(id, Recording or InputError), ...]``.

    The id is the file's path in the study, with ``[Sheet]`` for each sheet of a workbook of
    several (:func:`synergysim.emg.recording_id`'s rule). A sheet that cannot be read or placed is
    an error of its own and the file's other sheets are kept; a file that cannot be read at all
    raises.
    """
    from synergysim.io import read_recordings
    from synergysim.io.study import place_recording

    path, root = Path(path), Path(root)
    relative = path.relative_to(root).as_posix()
    options = reading_options(reading)
    try:
        recordings = read_recordings(path, **options)
    except InputError:
        sheets = _workbook_sheets(path, options)
        if len(sheets) < 2:
            raise
        found = []  # one sheet spoils the workbook's read: read each on its own
        for sheet in sheets:
            try:
                found.append((f"{relative}[{sheet}]", read_recording(path, root, reading, sheet=sheet)))
            except InputError as error:
                found.append((f"{relative}[{sheet}]", error))
        return found
    found = []
    for recording in recordings:
        rid = recording_unit_id(relative, recording)
        try:
            found.append((rid, place_recording(recording, path, root, subjects=reading.get("subjects"))))
        except InputError as error:
            found.append((rid, error))
    return found


def _workbook_sheets(path: Path, options: dict) -> list[str]:
    """The sheets of a workbook read without ``sheet`` (empty for any other file)."""
    from synergysim.io import detect_format
    from synergysim.io.excel import sheet_names

    if options.get("sheet") is not None:
        return []
    try:
        if (options.get("fmt") or detect_format(path)) not in ("xlsx", "excel"):
            return []
        return sheet_names(path)
    except InputError:
        return []


def recording_unit_id(relative: str, recording) -> str:
    """A recording's id in the run's tables: its file's path in the study, with ``[Sheet]`` for one
    sheet of a workbook of several (the suffix :func:`synergysim.emg.recording_id` gives)."""
    from synergysim.emg import recording_id

    full, source = recording_id(recording, 0), str(recording.source)
    return relative + (full[len(source):] if recording.source is not None and full.startswith(source) else "")


#: What a unit records as its recording's (or trial's) failure: the project's bad-input error (the
#: readers turn their libraries' exceptions into it, naming the file) and the OS errors of reading
#: the file. Anything else is a bug and stops the run with its traceback.
RECORDING_ERRORS = (InputError, OSError)


def _failure(stage: str, error: InputError) -> dict:
    """A unit's failure row: the stage and the reason (an :class:`InputError`'s own words)."""
    return {"failure": {"stage": stage, "reason": error.reason}}


def _input_error(error: InputError | OSError, path) -> InputError:
    """An OS error of reading ``path`` as the InputError naming it (an InputError as it is)."""
    if isinstance(error, InputError):
        return error
    return InputError(getattr(error, "filename", None) or path, f"cannot be read: {error.strerror or error}")


def recording_config(config: dict) -> dict:
    """The sections of a run's configuration the recording unit depends on (``reading``,
    ``trials``, ``activations`` and the task of ``[model]``: its channels decide which recorded
    channels are warned about as unused)."""
    model = config.get("model") or {}
    return {"reading": config["reading"], "trials": config["trials"], "activations": config["activations"],
            "model": {key: model.get(key) for key in ("joint", "task", "channels")}}


def recording_unit(path: str, root: str, config: dict) -> dict:
    """Read one study file and localise the trials of each of its recordings (a unit of work; runs
    on any worker).

    Returns ``{"recordings": [part, ...], "seconds"}``, one part per recording of the file (one per
    sheet of a workbook, :func:`read_study_file`): ``{"id", "recording": row, "trials": [rows],
    "localisation_data": dict, "warnings": [...], "notes": [...]}`` or ``{"id", "failure":
    {"stage", "reason"}}``; with ``"trials"`` every trial row of the file's recordings and, for a
    file of one recording, its ``"recording"`` row and ``"localisation_data"`` (the flat form a caller
    of single-recording files reads). ``{"failure": ...}`` (with the parts) when no recording of the
    file can be analysed, ``{"failure": ...}`` alone when the file cannot be read.
    """
    started = time.perf_counter()
    path, root = Path(path), Path(root)
    try:
        found = read_study_file(path, root, config["reading"])
    except RECORDING_ERRORS as error:  # a file that cannot be read is a failure row; a bug stops the run
        return _failure("read", _input_error(error, path))
    parts = []
    for rid, recording in found:
        if isinstance(recording, BaseException):
            parts.append({"id": rid, **_failure("read", recording)})
        else:
            parts.append({"id": rid, **_recording_part(rid, recording, path, root, config)})
    done = [part for part in parts if "failure" not in part]
    if not done:
        return {"failure": parts[0]["failure"], "recordings": parts}
    value = {"recordings": parts, "trials": [row for part in done for row in part["trials"]]}
    if len(parts) == 1:
        value.update(recording=parts[0]["recording"], localisation_data=parts[0]["localisation_data"])
    return {**value, "seconds": time.perf_counter() - started}


def _recording_part(rid: str, recording, path: Path, root: Path, config: dict) -> dict:
    """One recording's rows: its trials localised (from the EMG, else events or the torque/force
    channel, ``localised_from``), its warnings, the localisation figure's data."""
    try:
        from synergysim.emg.trials import locate_recording_activity

        localisation = locate_recording_activity(recording, **_options(config["trials"]))
        trials = list(localisation.trials)
        if not trials:  # the last note says why and what to do (--times / --event)
            reason = localisation.notes[-1] if localisation.notes else "no contraction found (no trial localised)"
            raise InputError(path, reason)
    except InputError as error:
        return _failure("trials", error)
    from synergysim.report.figure_data import localisation_data

    figure_data = localisation_data(recording, localisation)  # the figure's data (the reader's browser draws it)
    warnings = recording.warnings + unused_channel_warnings(recording.muscles, config.get("model"))
    row = {
        "recording": rid,
        "file": path.relative_to(root).as_posix(),
        "sheet": recording.metadata.get("sheet"),
        "subject": recording.subject,
        "knee_angle_deg": recording.knee_angle_deg,
        "position": recording.position,
        "format": recording.format,
        "rate_hz": recording.rate_hz,
        "n_samples": recording.n_samples,
        "duration_s": recording.duration_s,
        "muscles": ",".join(recording.muscles),
        "n_trials": len(trials),
        "snr_db": float(localisation.snr_db),
        "spectrogram_nfft": localisation.nfft,  # the FFT length the activity curve's segments are padded to
        "localised_from": localisation.method,
        "warnings": "\n".join(warnings),  # one line per warning
    }
    trial_rows = [
        {"recording": rid, "subject": recording.subject, "knee_angle_deg": recording.knee_angle_deg,
         "position": recording.position, "trial": t.index, "start_s": t.start_s, "end_s": t.end_s,
         "centre_s": t.centre_s, "localised_from": localisation.method}
        for t in trials
    ]
    for trial_row, measured in zip(trial_rows, _measured_rows(recording, trials)):
        trial_row.update(measured)
    try:  # its share of the activations, so the signal is read once (the study-wide steps need no signal)
        activity = recording_activity(recording, rid, trials, config["activations"])
    except InputError as error:
        return _failure("activations", error)
    return {"recording": row, "trials": trial_rows, "localisation_data": figure_data, "warnings": warnings,
            "notes": list(localisation.notes), "activity": activity}


def study_task(model_section: dict | None):
    """The run's :class:`~synergysim.task.Task` from its ``[model]`` section (``joint``, ``task``,
    ``channels``; the knee's extension with the seven channels when unset)."""
    from synergysim.task import make_task

    section = model_section or {}
    try:
        return make_task(section.get("joint") or "knee", task=section.get("task") or None,
                         channels=section.get("channels") or None)
    except InputError as error:
        raise InputError(f"[model] {error.source}", error.reason) from None


def unused_channel_warnings(recorded, model_section: dict | None) -> list[str]:
    """One warning per recorded EMG channel that is not one of the task's channels (``[model]
    channels``, the joint's default set when unset): its activations are in the activation,
    correlation and synergy tables, but no model muscle is driven by it in the torques and the
    searches, so the recordings table and the report say so (nothing accepted and then ignored)."""
    task = study_task(model_section)
    unused = [channel for channel in recorded if channel not in task.channels]
    if not unused:
        return []
    declared = ", ".join(f'"{c}"' for c in dict.fromkeys([*task.channels, *unused]))
    return [f"EMG channel {channel} is not one of the {task.joint} task's channels ({', '.join(task.channels)}): "
            f"it is in the activation tables but drives no model muscle in the torques and searches; "
            f"to use it, declare [model] channels = [{declared}]" for channel in unused]


def _activation_options(section: dict, model_section: dict | None = None) -> dict:
    """The ``[activations]`` section as :func:`synergysim.emg.activations.activation_options`
    (an option it cannot use named ``[activations] <option>``), the paper's reference the task's
    (``[model]`` section)."""
    from synergysim.emg.activations import activation_options

    try:
        return activation_options(**_options(section), task=study_task(model_section))
    except InputError as error:
        raise InputError(f"[activations] {error.source}", error.reason) from None


def recording_activity(recording, rid: str, trials, section: dict):
    """One recording's :class:`~synergysim.emg.activations.RecordingActivity` for its localised
    ``trials`` (the ``[activations]`` options), without the localisation (the part a run keeps)."""
    from synergysim.emg.activations import recording_activity as activity_of

    activity = activity_of(recording, rid, _activation_options(section), trials=trials)
    activity.localisation = None
    return activity


def _measured_rows(recording, trials) -> list[dict]:
    """Each trial's measured torque and angle columns (:mod:`synergysim.calibration.measured`);
    empty dicts for a recording without a torque or angle channel (its rows keep their columns),
    ``torque_flags = "unmeasured"`` when the torque cannot be measured (e.g. no rest to take the
    baseline from)."""
    from synergysim.calibration.measured import measurement_rows

    try:
        rows = measurement_rows(recording, trials)
    except InputError:
        return [{"measured_torque_nm": float("nan"), "torque_flags": "unmeasured"} for _ in trials]
    return [rows.get(int(t.index), {}) for t in trials]


def study_activations(activities: list, config: dict, *, where="study", full_activity=None, at_cutoff=None) -> dict:
    """Activations of every trial of the study (study-wide cut-off, per-subject normalisation)
    from each recording's :class:`~synergysim.emg.activations.RecordingActivity` (the recording
    units', in the tables' order; :func:`synergysim.emg.activations.combine_activities`).

    Returns ``{"table": DataFrame, "cutoff_hz", "spectrum": {"frequencies_hz", "amplitude"} |
    None, "quality": DataFrame | None, "clipping": DataFrame (muscle, n, n_clipped, share_clipped,
    max_ratio), "notes": [what was flagged, merged or clipped, "<recording id>: ..."], "methods":
    str | None, "failures": {recording id: reason}}`` (no failures: a recording that cannot give
    activations fails in its recording unit). ``where`` names the study in its errors. A run keeps
    each recording's share without its feature curves (:func:`light_activity`);
    ``full_activity(recording id)`` gives them back, one recording at a time, once the cut-off is known;
    or ``at_cutoff(activities, cutoff_hz)`` gives each one's features at the cut-off
    (:func:`~synergysim.emg.activations.features_at_cutoff`, e.g. computed where the curves are).

    An option of the ``[activations]`` section the recordings cannot satisfy (e.g. a
    ``reference_muscle`` not recorded) is an InputError naming ``[activations] <option>``.
    """
    from synergysim.emg.activations import activation_cutoff, combine_activities, features_at_cutoff

    options = _activation_options(config["activations"], config.get("model"))
    try:
        cutoff = activation_cutoff(activities, options, where=where)
        if cutoff is not None and at_cutoff is not None:
            activities = at_cutoff(activities, cutoff.cutoff_hz)
        elif cutoff is not None:
            activities = [features_at_cutoff(full_activity(a.rid) if a.curves is None else a, cutoff.cutoff_hz)
                          for a in activities]
        result = combine_activities(activities, options, where=where, cutoff=cutoff)
    except InputError as error:
        if error.source in options:
            raise InputError(f"[activations] {error.source}", error.reason) from None
        raise
    cutoff = result.cutoff
    spectrum = None
    if cutoff is not None:
        spectrum = {"frequencies_hz": np.asarray(cutoff.frequencies_hz), "amplitude": np.asarray(cutoff.amplitude),
                    "threshold": float(cutoff.threshold)}
    methods = result.methods_text()
    return {
        "table": result.table,
        "cutoff_hz": result.cutoff_hz,
        "spectrum": spectrum,
        "cutoff": cutoff,
        "quality": result.quality,
        "clipping": _clipping_table(result),
        "notes": list(result.notes),
        "methods": methods,
        "failures": {},
    }


def light_activity(activity):
    """A recording's activity share without its feature curves (``curves`` None: the part of a
    recording a run keeps in memory until the cut-off is known; the curves stay in the unit cache)."""
    import dataclasses

    return dataclasses.replace(activity, curves=None) if activity.curves else activity


#: Columns of the run's ``clipping`` table (:func:`synergysim.emg.clipping_summary`).
CLIPPING_COLUMNS = ["muscle", "n", "n_clipped", "share_clipped", "max_ratio"]


def _clipping_table(result):
    """Per muscle the activations with a ratio to the reference, how many were clipped to 1 and
    their share, and the largest ratio (an empty table when the method gives no ratios)."""
    import pandas as pd

    clipping = getattr(result, "clipping", None)
    if clipping is None:
        return pd.DataFrame(columns=CLIPPING_COLUMNS)
    return clipping.reset_index(drop=True)


# ----------------------------------------------------------------------------------------- trials


#: Options of the ``[model]`` section that are about the run's outputs, not the model.
OUTPUT_OPTIONS = ("opensim_files",)


def knee_model(model_options: dict):
    """The knee model of a ``[model]`` config section, built once per thread of this process
    (:func:`synergysim.model.knee_model_from_options`: threads of a Dask worker must not share an
    OpenSim model, whose one working State holds the knee angle and activations)."""
    from synergysim.model import knee_model_from_options

    return knee_model_from_options({k: v for k, v in model_options.items() if k not in OUTPUT_OPTIONS})


def unit_seed(base_seed: int, unit_id: str) -> int:
    """A seed for one unit, fixed by the base seed and the unit's id (not by the order units run)."""
    return (int(base_seed) * 1_000_003 + zlib.crc32(unit_id.encode())) % (2**31 - 1)


def natural_vector(activations: dict, channels=CANONICAL_MUSCLES) -> np.ndarray:
    """Activations in the task's channel order (``channels``; the knee's RF VL VM ST BF MG TA);
    muscles not recorded are 0 (passive).

    Values are taken as the EMG step gave them (it clips to [0, 1] and records it); the model
    rejects anything outside, so a trial with such a value fails with the reason.
    """
    return np.array([float(activations.get(m, 0.0)) for m in channels])


def torque_methods(method: str) -> list[str]:
    """The torque methods of a ``[torque] method`` option (``"both"``: every one of
    :data:`synergysim.protocol.TORQUE_METHODS`, static first)."""
    from synergysim.protocol import TORQUE_METHODS

    return list(TORQUE_METHODS) if method == "both" else [method]


def trial_unit(trial: dict, config: dict, opensim_target=None) -> dict:
    """Knee torque of one trial's natural activations and the evolved patterns with the same torque.

    ``trial``: ``{"recording", "subject", "knee_angle_deg", "position", "trial", "activations": {muscle: value}}``
    (and in a calibrated run ``model_label``, which model the ``[model]`` section is: the subject's
    calibrated ``.osim`` or the generic model);
    ``config``: the ``model``, ``torque`` and ``evolve`` sections. Returns rows of the ``torques``,
    ``torque_muscles``, ``evolved`` and ``comparison`` tables and, unless ``[model] opensim_files``
    is false, ``opensim_files``: the trial as OpenSim files (``{"controls.sto": bytes,
    "coordinates.mot": bytes}``, :func:`synergysim.model.opensim_files.write_trial_files`), or
    ``{"failure": {"stage", "reason"}}`` (with the rows done before the failure).
    ``opensim_target``: ``(folder, stem)`` to write the OpenSim files into as well
    (``<folder>/<stem>_controls.sto``, ...: the run's ``OUT/opensim/``), or None.
    """
    return trials_unit([trial], config, opensim_targets=[opensim_target])[0]


def trials_unit(trials: list[dict], config: dict, *, opensim_targets=None) -> list[dict]:
    """:func:`trial_unit` of several trials (a recording's, on the same model), in their order
    (``opensim_targets``: each one's ``opensim_target``, or None).

    With ``[evolve] batched`` (``"auto"``: the ga with the static evaluator), every run of every
    trial is evolved in one :func:`synergysim.evolve.evolve_trials_batched` call; each run keeps
    its own seed (:func:`unit_seed` of the trial) and its result does not depend on which trials
    share the call.
    """
    batched = evolve_batched(config["evolve"])
    values, pending = [], []
    for trial, target in zip(trials, opensim_targets or [None] * len(trials)):
        trial_started = time.perf_counter()
        value, context = _trial_torques(trial, config, opensim_target=target)
        if context is not None and not batched:
            try:
                value["evolved"], value["comparison"] = _evolve_trial(*context, config)
            except InputError as error:
                value = {**_failure("evolve", error), **value}
                context = None
        if context is not None:
            pending.append((len(values), context))
        value["seconds"] = time.perf_counter() - trial_started
        values.append(value)
    if batched and pending:
        evolve_started = time.perf_counter()
        try:
            rows = _evolve_trials_batched([context for _, context in pending], config)
        except InputError as error:
            rows = [_failure("evolve", error)] * len(pending)
        share = (time.perf_counter() - evolve_started) / len(pending)
        for (index, _), done in zip(pending, rows):
            if "failure" in done:
                values[index] = {**done, **values[index]}
            else:
                values[index]["evolved"], values[index]["comparison"] = done["evolved"], done["comparison"]
            values[index]["seconds"] += share
    for value in values:
        if "failure" in value:
            value.pop("seconds", None)
    return values


def evolve_batched(evolve: dict) -> bool:
    """Whether the ``[evolve]`` section's runs are evolved batched (``batched``: ``"auto"`` when
    the solver is the ga with the static evaluator and no ``ga_operators``); ``true`` for another
    solver is an InputError naming ``[evolve] batched``."""
    batched = evolve.get("batched", "auto")
    can = evolve["solver"] == "ga" and evolve.get("evaluator", "static") == "static" and not evolve.get("ga_operators")
    if batched == "auto":
        return can
    if batched and not can:
        raise InputError("[evolve] batched", f"needs solver = \"ga\" and evaluator = \"static\" without ga_operators, "
                                             f"got solver = {evolve['solver']!r}, evaluator = {evolve.get('evaluator')!r}")
    return bool(batched)


def _trial_torques(trial: dict, config: dict, *, opensim_target=None):
    """One trial's torque rows and OpenSim files: ``(value, context)``, context the arguments of
    :func:`_evolve_trial` (None when the trial failed; value then holds the failure)."""
    unit_id = f"{trial['recording']}#{trial['trial']}"
    keys = {k: trial[k] for k in ("recording", "subject", "knee_angle_deg", "position", "trial")}
    angle = float(trial["knee_angle_deg"])
    natural = natural_vector(trial["activations"])
    natural_dict = dict(zip(CANONICAL_MUSCLES, natural.tolist()))
    try:
        from synergysim.protocol import counter_torque_protocol, isometric_knee_torque

        model = knee_model(config["model"])
        if model.channels != CANONICAL_MUSCLES:  # another task's channels, in its order
            natural = natural_vector(trial["activations"], model.channels)
            natural_dict = dict(zip(model.channels, natural.tolist()))
        torque_rows, muscle_rows = [], []
        rest = rest_torque(model, angle)
        for method in torque_methods(config["torque"]["method"]):
            if method == "static":
                result = isometric_knee_torque(model, angle, natural_dict)
                torque_rows.append({**keys, "method": "static", "muscle_torque_nm": float(result.knee_torque_nm),
                                    "active_torque_nm": float(result.knee_torque_nm) - rest,
                                    "gravity_moment_nm": float(result.gravity_moment_nm), "counter_torque_nm": float("nan")})
                for contribution in result.muscles:
                    muscle_rows.append({**keys, "muscle": contribution.muscle, "activation": float(contribution.activation),
                                        "moment_arm_m": float(contribution.moment_arm_m),
                                        "tendon_force_n": float(contribution.tendon_force_n),
                                        "fibre_length_m": float(contribution.fibre_length_m),
                                        "torque_nm": float(contribution.torque_nm)})
                if result.other_muscles_nm != 0.0:  # the undriven muscles of the joint, passive: one row
                    muscle_rows.append({**keys, "muscle": PASSIVE_ROW, "activation": 0.0, "moment_arm_m": float("nan"),
                                        "tendon_force_n": float("nan"), "fibre_length_m": float("nan"),
                                        "torque_nm": float(result.other_muscles_nm)})
            else:
                result = counter_torque_protocol(model, angle, natural_dict, **_options(config["torque"], "method"))
                torque_rows.append({**keys, "method": "counter-torque", "muscle_torque_nm": float(result.muscle_torque_nm),
                                    "active_torque_nm": float(result.muscle_torque_nm) - rest,
                                    "gravity_moment_nm": float(result.gravity_moment_nm),
                                    "counter_torque_nm": float(result.counter_torque_nm)})
        target_torque = torque_rows[0]["muscle_torque_nm"]
        if trial.get("model_label"):  # a calibrated run says which model gave each torque
            for row in torque_rows:
                row["model"] = trial["model_label"]
    except InputError as error:
        return _failure("torque", error), None
    done = {"torques": torque_rows, "torque_muscles": muscle_rows}
    if config["model"].get("opensim_files", True):
        try:
            done["opensim_files"] = opensim_trial_files(model, angle, natural_dict, target=opensim_target)
        except InputError as error:
            return {**_failure("opensim files", error), **done}, None
    return done, (keys, unit_id, angle, natural, target_torque, model)


def rest_torque(model, angle_deg: float) -> float:
    """The muscles' torque at rest (every channel 0: passive force, and the minimum activation
    OpenSim clamps to) at ``angle_deg``, N·m, task-positive, by the static solve; once per model and
    angle. A trial's ``active_torque_nm`` is its torque minus this, like with like with a
    dynamometer's plateau minus rest (issue 18)."""
    from synergysim.protocol import isometric_knee_torque

    return model.cached(f"rest_{float(angle_deg):.9g}", lambda: float(
        isometric_knee_torque(model, angle_deg, {}, include_gravity=False).knee_torque_nm))


def opensim_trial_files(model, angle_deg: float, activations: dict, *, target=None) -> dict[str, bytes]:
    """A trial's model-muscle activations (``controls.sto``) and knee angle (``coordinates.mot``)
    as OpenSim files (:func:`synergysim.model.opensim_files.trial_file_bytes`), as bytes by the
    file name's ending (the run writes them as ``OUT/opensim/<stem>_<ending>``). With ``target``
    ``(folder, stem)`` they are written there too, once, atomically and without the fsync: the
    unit's cache entry holds the same bytes, and a later run into the folder compares each file
    with them and rewrites one that differs (:func:`synergysim.study.pipeline._written`)."""
    from synergysim._atomic import atomic_write_bytes
    from synergysim.model.opensim_files import trial_file_bytes

    files = trial_file_bytes(model, angle_deg, model.model_activations(activations))
    if target is not None:
        folder, stem = target
        for ending, data in files.items():
            atomic_write_bytes(Path(folder) / f"{stem}_{ending}", data, durable=False)
    return files


def _run_seeds(evolve: dict, unit_id: str) -> list[int]:
    """The seed of each run of a trial (fixed by ``[evolve] seed`` and the trial's id)."""
    return [unit_seed(int(evolve["seed"]) + run - 1, unit_id) for run in range(1, int(evolve["runs"]) + 1)]


def _evolve_trial(keys, unit_id, angle, natural, target_torque, model, config):
    """Evolved patterns for one trial (``runs`` seeds, each by pymoo's GA or the configured
    solver) and their comparison with the natural one."""
    from synergysim.evolve import evolve_activations
    from synergysim.protocol import knee_torque_function

    options = {k: v for k, v in config["evolve"].items() if k not in ("solver", "runs", "seed", "batched")}
    solver = config["evolve"]["solver"]
    knee = knee_torque_function(model)
    outcomes = [evolve_activations(knee, angle_deg=angle, target_torque_nm=target_torque, natural_activations=natural,
                                   solver=solver, seed=seed, **_options(options))
                for seed in _run_seeds(config["evolve"], unit_id)]
    return _evolved_rows(keys, unit_id, natural, target_torque, outcomes, config["evolve"], batched=False,
                         channels=knee.channels, agonists=knee.agonists)


def _evolve_trials_batched(contexts, config) -> list[dict]:
    """Every run of every trial of ``contexts`` (the :func:`_evolve_trial` arguments of trials on
    one model) in one :func:`synergysim.evolve.evolve_trials_batched` call; per trial
    ``{"evolved", "comparison"}`` rows."""
    from synergysim.evolve import evolve_trials_batched, make_target
    from synergysim.protocol import knee_torque_function

    evolve = config["evolve"]
    knee = knee_torque_function(contexts[0][5])
    targets, seeds = [], []
    for keys, unit_id, angle, natural, target_torque, _ in contexts:
        target = make_target(knee, angle_deg=angle, target_torque_nm=target_torque, natural_activations=natural)
        for seed in _run_seeds(evolve, unit_id):
            targets.append(target)
            seeds.append(seed)
    outcomes = evolve_trials_batched(knee, targets, seeds=seeds, generations=int(evolve["generations"]),
                                     population=int(evolve["population"]), max_gene=bool(evolve.get("max_gene", True)))
    runs, rows = int(evolve["runs"]), []
    for index, (keys, unit_id, angle, natural, target_torque, _) in enumerate(contexts):
        evolved, comparison = _evolved_rows(keys, unit_id, natural, target_torque,
                                            outcomes[index * runs:(index + 1) * runs], evolve, batched=True,
                                            channels=knee.channels, agonists=knee.agonists)
        rows.append({"evolved": evolved, "comparison": comparison})
    return rows


def _evolved_rows(keys, unit_id, natural, target_torque, outcomes, evolve: dict, *, batched: bool,
                  channels=CANONICAL_MUSCLES, agonists=None):
    """Rows of the ``evolved`` and ``comparison`` tables of a trial's runs (``batched``: by the
    batched GA, recorded in the comparison table). The knee's comparison has the quadriceps'
    share; another task's the share of its agonists (``agonist_share_*``)."""
    from synergysim.evolve import compare_patterns

    solver = evolve["solver"]
    evolved_rows, comparison_rows = [], []
    for run, (seed, outcome) in enumerate(zip(_run_seeds(evolve, unit_id), outcomes), start=1):
        pattern = np.asarray(outcome.activations, dtype=float)
        evolved_torque = float(outcome.knee_torque_nm)
        comparison = compare_patterns(natural, pattern, natural_torque_nm=target_torque, evolved_torque_nm=evolved_torque,
                                      channels=channels, agonists=agonists)
        share = "quadriceps_share" if tuple(channels) == CANONICAL_MUSCLES else "agonist_share"
        comparison_rows.append({
            **keys, "solver": solver, "run": run, "seed": seed, "batched": batched,
            "target_torque_nm": float(target_torque),
            "evolved_torque_nm": evolved_torque,
            "torque_error_pct": 100.0 * float(outcome.torque_error),
            "fitness": float(outcome.fitness),
            "resting_angle_deg": float(outcome.resting_angle_deg),
            "equilibrium_stable": bool(outcome.info["equilibrium_stable"]),
            "n_evaluations": int(outcome.n_evaluations),
            "cosine_similarity": float(comparison["cosine"]),
            "pearson_r": float(comparison["pearson_r"]),
            "mean_absolute_difference": float(comparison["mean_absolute_difference"]),
            f"{share}_natural": float(comparison[share]["natural"]),
            f"{share}_evolved": float(comparison[share]["evolved"]),
        })
        for index, muscle in enumerate(channels):
            evolved_rows.append({**keys, "solver": solver, "run": run, "muscle": muscle,
                                 "natural": float(natural[index]), "evolved": float(pattern[index]),
                                 "difference": float(pattern[index] - natural[index])})
    return evolved_rows, comparison_rows


# ------------------------------------------------------------------------------- calibration


def calibration_unit(activations, trials, config: dict) -> dict:
    """Every subject calibrated (:func:`synergysim.study.calibration.calibrate_subjects`) on the
    generic model of the ``[model]`` section, by the ``[calibration]`` section (a study-level unit)."""
    from synergysim.study.calibration import calibrate_subjects, calibration_mode

    mode = calibration_mode(config["calibration"], trials, task=study_task(config["model"]))
    return calibrate_subjects(activations, trials, knee_model(config["model"]), config["calibration"], mode=mode,
                              model_options=config["model"])


# ------------------------------------------------------------------------------ the model, the leg


def model_description(model_options: dict) -> dict:
    """What the run's knee model is, for provenance: its source, knee coordinate and range, its
    muscles and which EMG channels drive each (``muscle_map``, :meth:`MuscleMap.to_dict`).

    Raises :class:`InputError` when the ``[model]`` section does not give a usable model.
    """
    model = knee_model(model_options)
    if model_options.get("channels"):  # a declared channel set: each channel must drive a muscle of the joint
        unplaced = [c for c in model.channels if c not in model.muscle_map.channels and c not in model.muscle_map.ignored]
        if unplaced:
            try:
                model.check_activations({unplaced[0]: 1.0})
            except InputError as error:
                raise InputError("[model] channels", error.reason) from None
    return {"source": str(model.source), "knee_coordinate": model.knee_coordinate, **model.task.describe(),
            "angle_range_deg": [float(v) for v in model.angle_range_deg],
            "model_muscles": list(model.model_muscles), "muscle_map": model.muscle_map.to_dict()}


def leg_trial(torques, activations) -> dict | None:
    """The trial the report pictures: the strongest (largest muscle torque, first method), with
    its activations and the counter torque that holds it (the protocol's, or at equilibrium
    muscles + gravity, extension positive). None when no trial has a torque."""
    if not len(torques):
        return None
    first = torques[torques["method"] == torques["method"].iloc[0]]
    row = first.sort_values("muscle_torque_nm", ascending=False, kind="mergesort").iloc[0]
    part = activations[(activations["recording"] == row["recording"]) & (activations["trial"] == row["trial"])]
    counter = float(row["counter_torque_nm"])
    if not np.isfinite(counter):
        from synergysim.protocol.gravity import holding_counter_torque

        counter = float(holding_counter_torque(float(row["muscle_torque_nm"]), float(row["gravity_moment_nm"])))
    return {"recording": str(row["recording"]), "subject": str(row["subject"]), "trial": int(row["trial"]),
            "knee_angle_deg": float(row["knee_angle_deg"]), "method": str(row["method"]),
            "muscle_torque_nm": float(row["muscle_torque_nm"]), "counter_torque_nm": counter,
            "activations": {str(m): float(a) for m, a in zip(part["muscle"], part["activation"])}}


def leg_unit(trial: dict, model_options: dict) -> dict:
    """The leg picture's document (stored as ``OUT/leg_geometry.json``): the trial of
    :func:`leg_trial` and the model's geometry at its angle and activations
    (:meth:`KneeModel.leg_geometry`), everything the report needs to draw it."""
    model = knee_model(model_options)
    if model.task.is_knee:
        geometry = model.leg_geometry(trial["knee_angle_deg"], trial["activations"])
    else:  # another joint: its two segments (synergysim.model.picture.segment_geometry)
        from synergysim.model.picture import segment_geometry

        geometry = segment_geometry(model, trial["knee_angle_deg"], trial["activations"])
    return {**{k: v for k, v in trial.items() if k != "activations"}, "geometry": geometry}


# ------------------------------------------------------------------------------ study analyses


def study_analyses(tables: dict, config: dict, *, of_activations: dict | None = None) -> dict:
    """Muscle-angle correlations, synergies and sub-maximal trials from the run's tables.

    Returns tables ``correlations``, ``synergies``, ``submaximal`` (and ``failures``: analysis ->
    reason for an analysis that could not be done, e.g. too few trials). ``of_activations``: what
    :func:`activation_analyses` gave for ``tables["activations"]`` (e.g. computed on a worker
    while the trial units ran), else computed here.
    """
    import pandas as pd

    if of_activations is None:
        of_activations = activation_analyses(tables["activations"], config)
    results = {**of_activations, "failures": dict(of_activations["failures"])}
    try:
        results["submaximal"] = submaximal_table(tables["torques"], tables["activations"], config["submaximal"])
    except InputError as error:
        results["submaximal"] = pd.DataFrame(columns=["recording", "subject", "knee_angle_deg", "trial", "submaximal"])
        results["failures"]["submaximal"] = _failure("submaximal", error)["failure"]["reason"]
    return results


def activation_analyses(activations, config: dict) -> dict:
    """The analyses of :func:`study_analyses` that read only the activations table: muscle-angle
    correlations and synergies (tables ``correlations``, ``synergies``, ``synergy_vaf`` and
    ``failures``). They do not depend on the trial units, so a run can compute them beside those."""
    import pandas as pd

    results: dict = {"failures": {}}
    try:
        from synergysim.emg.analysis import muscle_angle_correlations

        results["correlations"] = muscle_angle_correlations(activations, **_options(config["correlations"]))
    except InputError as error:  # an analysis the study cannot give (too few trials, ...); a bug stops the run
        results["correlations"] = pd.DataFrame(columns=["subject", "muscle", "r", "p", "n"])
        results["failures"]["correlations"] = _failure("correlations", error)["failure"]["reason"]
    from synergysim.synergies import SYNERGY_COLUMNS, SYNERGY_VAF_COLUMNS, synergy_tables

    try:
        results["synergies"], results["synergy_vaf"] = synergy_tables(activations, config["synergies"])
    except InputError as error:
        results["synergies"] = pd.DataFrame(columns=SYNERGY_COLUMNS)
        results["synergy_vaf"] = pd.DataFrame(columns=SYNERGY_VAF_COLUMNS)
        results["failures"]["synergies"] = _failure("synergies", error)["failure"]["reason"]
    return results


def submaximal_table(torques, activations, options: dict):
    """Sub-maximal trials flagged from the knee torque of each trial (the paper's Fig. 9)."""
    from synergysim.emg.analysis import flag_submaximal

    static = torques[torques["method"] == torques["method"].iloc[0]] if len(torques) else torques
    return flag_submaximal(static, **_options(options))
