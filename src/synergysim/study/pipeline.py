"""The stages of a study run in order, from the study's files to its tables:

recordings (read, localise, each one's share of the activations) -> activations (study-wide
cut-off, per-subject normalisation) -> the knee model -> calibration (with measured torque) ->
trial units (torque, OpenSim files, evolved patterns; a recording's trials in one call) ->
study-level analyses (correlations, synergies, sub-maximal trials) -> closed loop (when
enabled) -> the leg the report pictures. See :mod:`synergysim.study.stages` for the units.
"""

from __future__ import annotations

import json
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from synergysim.errors import InputError
from synergysim.report.figure_data import figure_data_npz, localisation_file_name
from synergysim.study import stages
from synergysim.study.calibration import calibration_mode, tables as calibration_tables
from synergysim.study.config import section_hash
from synergysim.study.executors import SerialExecutor, run_units, study_unit, writes_where_computed
from synergysim.study.store import UnitCache, atomic_write_bytes, file_sha256, text_sha256, write_table

FAILURE_COLUMNS = ["file", "stage", "reason"]
#: Why a resumed run stops when a recording unit it reuses is gone from the cache before its curves are read back.
GONE_FROM_CACHE = "its recording unit is no longer in the cache (OUT/cache): run again without --resume"


def table_of(rows, columns=None) -> pd.DataFrame:
    frame = pd.DataFrame(rows, columns=columns) if rows else pd.DataFrame(columns=columns or [])
    return frame


def table_hash(frame: pd.DataFrame) -> str:
    """sha256 of a table's columns and values (what a unit computed from it depends on)."""
    rows = pd.util.hash_pandas_object(frame, index=False).to_numpy().tobytes() if len(frame) else b""
    return text_sha256(",".join(map(str, frame.columns)), rows.hex())


def sorted_table(frame: pd.DataFrame, by) -> pd.DataFrame:
    by = [c for c in by if c in frame.columns]
    if not by or frame.empty:
        return frame.reset_index(drop=True)
    return frame.sort_values(by, kind="mergesort").reset_index(drop=True)


def run_pipeline(root, relative, hashes, config, *, executor, cache, progress, counts, out, odd_entries=()):
    # a study folder's odd entries (links leaving it, dangling links, devices, unlistable folders)
    # are failures of their own, each also a warning (synergysim.io.study.study_entries)
    failures: list[dict] = [{"file": where, "stage": "reading", "reason": reason} for where, reason in odd_entries]
    for where, reason in odd_entries:
        progress.warn(f"{where}: {reason}")
    # 1. recording units: read, localise trials
    recording_config = stages.recording_config(config)
    recording_section = section_hash(recording_config, *recording_config)  # every section the unit reads
    # one worker builds the generic model's fast torque evaluator for the trial units (its tables:
    # OpenSim's path lengths and moment arms, the tendon forces) ahead of its recording units, and
    # every other builds the model and is sent the evaluator (instead of building its own), between
    # its recording units (in this process the model unit builds the model and the first trial
    # unit its evaluator, below)
    surface = executor.later(_model_surface, config["model"])
    executor.prepare(_warm_model, config["model"], surface)
    units = []
    for rel, file in relative.items():
        key = text_sha256("recording", stages.UNIT_VERSION, rel, hashes[rel], recording_section)
        units.append((rel, key, (str(file), str(root), recording_config)))
    recording_results = run_units("recording", units, stages.recording_unit, executor=executor, cache=cache,
                                  progress=progress, counts=counts, keep=_RecordingKeeper(out))
    good = {}  # recording id -> its rows (each sheet of a workbook is a recording: file.xlsx[Sheet])
    file_of = {}  # recording id -> the study file holding it
    for rel in relative:
        value = recording_results[rel]
        parts = value.get("recordings") or [{"id": rel, "failure": value["failure"]}]
        for part in parts:
            if "failure" in part:
                failures.append({"file": part["id"], "stage": part["failure"]["stage"],
                                 "reason": part["failure"]["reason"]})
                progress.error(f"{part['id']}: {part['failure']['reason']}")
                continue
            good[part["id"]], file_of[part["id"]] = part, rel
            for warning in part.get("warnings", []):
                progress.warn(f"{part['id']}: {warning}")
    if not good:
        if out is not None:
            write_table(out, "failures", table_of(failures, FAILURE_COLUMNS))
        listed = "; ".join(f"{f['file']}: {f['reason']}" for f in failures[:3])
        raise InputError(root, f"no usable recording ({len(failures)} file(s) failed: {listed})")

    # 2. activations, study level
    activation_key = text_sha256("activations", stages.UNIT_VERSION,
                                 *sorted(key for rel, key, _ in units if rel in set(file_of.values())),
                                 section_hash(config, "reading", "trials", "activations"))
    unit_key = {rel: key for rel, key, _ in units}

    def full_activity(rid):  # a recording's share with its feature curves, back from the unit cache
        value = cache.peek("recording", unit_key[file_of[rid]])
        if value is UnitCache.MISSING:
            raise InputError(rid, GONE_FROM_CACHE)
        return next(part for part in value["recordings"] if part["id"] == rid)["activity"]

    at_cutoff = None
    if writes_where_computed(executor, cache) and not isinstance(executor, SerialExecutor):
        # the workers read the feature curves back from the unit cache, each a share of the recordings
        def at_cutoff(activities, cutoff_hz):
            return _activities_at_cutoff(activities, cutoff_hz, {rid: unit_key[file_of[rid]] for rid in good},
                                         executor=executor, cache=cache)

    activations = study_unit("activations", activation_key, lambda: stages.study_activations(
        [part["activity"] for part in good.values()], config, where=str(root), full_activity=full_activity,
        at_cutoff=at_cutoff), cache=cache, progress=progress, counts=counts)
    for part in good.values():  # each recording's share is in the table now
        part.pop("activity", None)
    for rel, reason in activations["failures"].items():
        failures.append({"file": rel, "stage": "activations", "reason": reason})
        progress.error(f"{rel}: {reason}")
        good.pop(rel, None)
    activation_table = sorted_table(activations["table"], ["recording", "trial", "muscle"])

    # 3. the knee model (a [model] section that gives none is an unusable configuration), then the
    # trial units: torque of the natural pattern, the trial as OpenSim files, evolved patterns
    model_files = files_of_model(config["model"])
    model_section = text_sha256(section_hash(config, "model"), *(f"{p}={h}" for p, h in model_files.items()))
    model = study_unit("model", text_sha256("model", stages.UNIT_VERSION, model_section),
                        lambda: stages.model_description(config["model"]), cache=cache, progress=progress, counts=counts)

    # 3a. calibration against the dynamometer (a study-level unit; off for a study without torque
    # unless asked for), each calibrated subject's .osim written where its trial units load it
    trial_table = sorted_table(table_of([row for v in good.values() for row in v["trials"]]), ["recording", "trial"])
    calibration = None
    calibration_notes: list[str] = []
    if calibration_mode(config["calibration"], trial_table, task=stages.study_task(config["model"])) != "off":
        calibration_key = text_sha256("calibration", stages.UNIT_VERSION, activation_key, table_hash(trial_table),
                                      section_hash(config, "calibration"), model_section)
        calibration = study_unit("calibration", calibration_key,
                                  lambda: stages.calibration_unit(activation_table, trial_table, config),
                                  cache=cache, progress=progress, counts=counts)
        for subject, reason in calibration["failures"].items():
            calibration_notes.append(f"subject {subject} not calibrated (generic model): {reason}")
            progress.warn(calibration_notes[-1])
    with tempfile.TemporaryDirectory(prefix="synergysim-calibrated-") as scratch:
        osim_dir = (out / "calibration") if out is not None else Path(scratch)
        subject_models = _calibrated_models(calibration, config["model"], osim_dir)
        stems = _opensim_stems(sorted(good))
        # the units write their OpenSim files into OUT/opensim/ where they run, when they cache there
        opensim_folder = out / "opensim" if out is not None and writes_where_computed(executor, cache) else None
        # the analyses that read only the activations (correlations, synergies) run beside the
        # trial units when there are any to compute (on a worker, ahead of them; serial: when needed)
        beside: dict = {}

        def start_analyses(pending: int):
            if pending:
                beside["analyses"] = executor.later(stages.activation_analyses, activation_table,
                                                    {name: config[name] for name in ("correlations", "synergies")})
                executor.wait_prepared()  # every worker has the model's evaluator before its first trial unit

        trial_results, trial_units = _trial_results(activation_table, config, model_section, subject_models,
                                                    calibration, executor=executor, cache=cache, progress=progress,
                                                    counts=counts, keep=_TrialKeeper(out, stems),
                                                    opensim_folder=opensim_folder, stems=stems, before=start_analyses)
    rows = {name: [] for name in ("torques", "torque_muscles", "evolved", "comparison")}
    opensim_files = {}
    for unit_id, _, _ in trial_units:
        value = trial_results[unit_id]
        for name in rows:
            rows[name].extend(value.get(name, []))
        rel, trial = unit_id.rsplit("#", 1)
        for ending, data in value.get("opensim_files", {}).items():
            opensim_files[f"{stems[rel]}_trial{trial}_{ending}"] = data
        if "failure" in value:
            rel = unit_id.rsplit("#", 1)[0]
            failures.append({"file": rel, "stage": value["failure"]["stage"],
                             "reason": f"trial {unit_id.rsplit('#', 1)[1]}: {value['failure']['reason']}"})
            progress.error(f"{rel}: {failures[-1]['reason']}")
    keys = ["recording", "trial"]
    torques = _with_measured(sorted_table(table_of(rows["torques"]), [*keys, "method"]), trial_table)
    tables = {
        "recordings": sorted_table(table_of([v["recording"] for v in good.values()]), ["recording"]),
        "trials": trial_table,
        "activations": activation_table,
        "torques": torques,
        "torque_muscles": sorted_table(table_of(rows["torque_muscles"]), [*keys, "muscle"]),
        "evolved": sorted_table(table_of(rows["evolved"]), [*keys, "run", "muscle"]),
        "comparison": sorted_table(table_of(rows["comparison"]), [*keys, "run"]),
    }
    if not tables["recordings"].empty:
        tables["recordings"]["sha256"] = tables["recordings"]["file"].map(hashes)
    tables["clipping"] = activations["clipping"]
    tables.update(calibration_tables(calibration))

    # 4. study-level analyses (correlations, synergies, sub-maximal trials), a unit keyed by the
    # content of the tables they read and their own configuration sections
    analysis_key = text_sha256("analyses", stages.UNIT_VERSION, table_hash(tables["activations"]),
                               table_hash(tables["torques"]), section_hash(config, "correlations", "synergies", "submaximal"))
    analyses = dict(study_unit("analyses", analysis_key, lambda: stages.study_analyses(
        tables, config, of_activations=beside["analyses"].result() if "analyses" in beside else None),
        cache=cache, progress=progress, counts=counts))
    notes = calibration_notes + [f"{name} not computed: {reason}" for name, reason in analyses.pop("failures", {}).items()]
    for note in notes:
        progress.warn(note)
    tables.update(analyses)
    tables["failures"] = sorted_table(table_of(failures, FAILURE_COLUMNS), ["file", "stage"])

    # 4b. the closed loop ([closed_loop] enabled = true; off by default): the descending drive
    # fitted per angle to the activations and a hold with it, a study-level unit
    from synergysim.study import closed_loop_stage
    if config["closed_loop"]["enabled"]:
        counts.setdefault("closed_loop", {"cached": 0, "computed": 0})
        tables.update(study_unit("closed_loop", closed_loop_stage.cache_key(table_hash(activation_table), config, model_section),
                                  lambda: closed_loop_stage.closed_loop_unit(activation_table, config, progress=progress.log),
                                  cache=cache, progress=progress, counts=counts))
    elif out is not None:
        closed_loop_stage.remove_tables(out)

    # 5. the leg the report pictures (the strongest trial), its geometry computed here, once
    leg = None
    trial = stages.leg_trial(tables["torques"], tables["activations"]) if config["report"]["leg_picture"] else None
    if trial is not None:
        key = text_sha256("leg", stages.UNIT_VERSION, json.dumps(trial, sort_keys=True), model_section)
        try:
            leg = study_unit("leg", key, lambda: stages.leg_unit(trial, config["model"]), cache=cache,
                              progress=progress, counts=counts)
        except InputError as error:  # the model cannot give the leg at that trial: no picture, the run goes on
            notes.append(f"leg picture not drawn: {error}")
            progress.warn(notes[-1])
    extras = {
        "cutoff_hz": activations.get("cutoff_hz"),
        "spectrum": activations.get("spectrum"),
        "cutoff": activations.get("cutoff"),
        "quality": activations.get("quality"),
        "localisation_data": {rel: v.get("localisation_data") for rel, v in good.items()},
        "study": str(root),
        "notes": notes,
        "activation_notes": activations["notes"],
        "activation_methods": activations["methods"],
        "unit_seconds": {"recording": {rel: recording_results[rel].get("seconds") for rel in relative}},
        "model": model,
        "model_files": model_files,
        "leg": leg,
        "opensim_files": opensim_files,
    }
    if calibration is not None:
        extras["calibration"] = {
            "mode": calibration["mode"], "failures": calibration["failures"],
            "method": _calibration_method_text(),
            "subjects": {s: {k: v for k, v in entry.items() if k != "osim"} for s, entry in calibration["subjects"].items()},
            "osim": {s: text_sha256(entry["osim"].hex()) for s, entry in calibration["subjects"].items()},
        }
    return tables, extras


#: How many shares of the recordings the workers read back (a few per worker: even at the end).
AT_CUTOFF_SHARES = 4


def _activities_at_cutoff(activities, cutoff_hz: float, keys: dict, *, executor, cache) -> list:
    """Each recording's activity share with its features at ``cutoff_hz``
    (:func:`synergysim.emg.activations.features_at_cutoff`) from its curves in the unit cache, read
    back by the executor's workers (``keys``: recording id -> its recording unit's cache key), in
    the order of ``activities``."""
    from synergysim.emg.activations import features_at_cutoff

    done, wanted = {}, []
    for activity in activities:
        if activity.curves is None:
            wanted.append((activity.rid, keys[activity.rid]))
        else:  # its curves are here (e.g. none to drop)
            done[activity.rid] = features_at_cutoff(activity, cutoff_hz)
    shares = [wanted[i::AT_CUTOFF_SHARES] for i in range(AT_CUTOFF_SHARES) if wanted[i::AT_CUTOFF_SHARES]]
    calls = [(index, (str(cache.root), cache.unit_version, share, cutoff_hz)) for index, share in enumerate(shares)]
    for index, values in executor.run(_read_at_cutoff, calls):
        if isinstance(values, dict) and "failure" in values:  # a worker lost: its share read here
            values = _read_at_cutoff(*calls[index][1])
        if isinstance(values, dict):  # an entry gone from the cache
            raise InputError(values["rid"], values["missing"])
        done.update((value.rid, value) for value in values)
    return [done[activity.rid] for activity in activities]


def _read_at_cutoff(cache_root: str, unit_version: str, share: list, cutoff_hz: float):
    """:func:`_activities_at_cutoff`'s task: the recordings of ``share`` (``[(recording id, cache
    key)]``) at the cut-off, or ``{"rid", "missing"}`` for one whose unit is no longer in the cache."""
    from synergysim.emg.activations import features_at_cutoff

    cache = UnitCache(cache_root, unit_version=unit_version)
    values = []
    for rid, key in share:
        value = cache.peek("recording", key)
        if value is UnitCache.MISSING:
            return {"rid": rid, "missing": GONE_FROM_CACHE}
        values.append(features_at_cutoff(next(part for part in value["recordings"] if part["id"] == rid)["activity"],
                                         cutoff_hz))
    return values


def _calibration_method_text() -> str:
    from synergysim.calibration.measured import METHOD_TEXT

    return METHOD_TEXT


def _calibrated_models(calibration, model_options: dict, folder: Path) -> dict[str, dict]:
    """Subject -> the ``[model]`` options of its calibrated ``.osim`` (written into ``folder``) and
    the file's sha256; empty without calibration."""
    if calibration is None or not calibration["subjects"]:
        return {}
    folder.mkdir(parents=True, exist_ok=True)
    models = {}
    for subject, entry in calibration["subjects"].items():
        path = atomic_write_bytes(folder / f"{subject}.osim", entry["osim"])
        options = {key: value for key, value in model_options.items()  # the task and posture, not the generic's build
                   if key in ("hip_flexion_deg", "ankle_deg", "muscle_map", "opensim_files", "knee_coordinate", "flexion_sign",
                              "joint", "task", "channels")}
        models[subject] = {"options": {**options, "path": str(path)}, "sha256": file_sha256(path),
                           "label": entry["model"]}
    for old in folder.glob("*.osim"):  # calibrated models of an earlier run in this folder
        if old.stem not in models:
            old.unlink()
    return models


@dataclass(frozen=True)
class _RecordingKeeper:
    """What the run holds of a recording unit: its activity share without the feature curves
    (read back from the cache once the cut-off is known) and, with an output folder ``out``, its
    localisation figure's data written to ``OUT/figures/localisation/`` (its path held, not its
    arrays). Runs where the unit ran (:class:`synergysim.study.executors.UnitSink`)."""

    out: Path | None

    def __call__(self, rel, value):
        parts = []
        for part in value.get("recordings") or []:
            part = dict(part)
            if "activity" in part:
                part["activity"] = stages.light_activity(part["activity"])
            if self.out is not None and part.get("localisation_data"):
                part["localisation_data"] = atomic_write_bytes(
                    self.out / "figures" / "localisation" / localisation_file_name(part["id"]),
                    figure_data_npz(part["localisation_data"]))
            parts.append(part)
        value = {**value, "recordings": parts} if parts else value
        if len(parts) == 1 and "localisation_data" in value:
            value["localisation_data"] = parts[0].get("localisation_data")
        return value


def _written(path: Path, data: bytes) -> Path:
    """``path`` holding ``data``: written atomically unless it already holds them (the unit wrote it
    where it ran, or an earlier run of this folder did)."""
    try:
        if path.stat().st_size == len(data) and path.read_bytes() == data:
            return path
    except OSError:  # absent or unreadable: written below (a write that fails says why)
        pass
    return atomic_write_bytes(path, data)


@dataclass(frozen=True)
class _TrialKeeper:
    """What the run holds of a trial unit: with an output folder ``out``, its OpenSim files in
    ``OUT/opensim/`` (their paths held, not their bytes; written by the unit where it ran, or here
    from its cached bytes). Runs where the unit ran (:class:`synergysim.study.executors.UnitSink`)."""

    out: Path | None
    stems: dict

    def __call__(self, unit_id, value):
        files = value.get("opensim_files")
        if self.out is None or not files:
            return value
        rel, trial = unit_id.rsplit("#", 1)
        written = {ending: _written(self.out / "opensim" / f"{self.stems[rel]}_trial{trial}_{ending}", data)
                   for ending, data in files.items()}
        return {**value, "opensim_files": written}


def _trial_results(activation_table, config, model_section, subject_models, calibration, *, executor, cache,
                   progress, counts, keep=None, opensim_folder=None, stems=None, before=None):
    """The trial units (torque, OpenSim files, evolved patterns) of every trial: each calibrated
    subject's on its calibrated model with its calibrated activations, the others on the generic model.
    With ``opensim_folder``, each unit writes its OpenSim files there itself (``<stem>_trial<n>_...``,
    ``stems`` by recording; not part of the unit's key). ``before``: :func:`run_units`'."""
    from synergysim.study.calibration import calibrated_activations

    base_config = {"model": config["model"], "torque": config["torque"], "evolve": config["evolve"]}
    trial_section = text_sha256(model_section, section_hash(base_config, "torque", "evolve"))
    trial_units = []
    for (rel, trial), group in activation_table.groupby(["recording", "trial"], sort=True):
        first = group.iloc[0]
        subject = str(first["subject"])
        activations_dict = {str(m): float(a) for m, a in zip(group["muscle"], group["activation"])}
        trial_config, section = base_config, trial_section
        label = None
        if calibration is not None:
            label = "generic (not calibrated)"
        if subject in subject_models:
            chosen = subject_models[subject]
            activations_dict = calibrated_activations(group, calibration["subjects"][subject])
            trial_config = {**base_config, "model": chosen["options"]}
            section = text_sha256(trial_section, chosen["sha256"])
            label = chosen["label"]
        payload = {"recording": rel, "subject": first["subject"], "knee_angle_deg": float(first["knee_angle_deg"]),
                   "position": first.get("position"), "trial": int(trial), "activations": activations_dict}
        if label is not None:
            payload["model_label"] = label
        unit_id = f"{rel}#{int(trial)}"
        key = text_sha256("trial", stages.UNIT_VERSION, unit_id, json.dumps(payload, sort_keys=True, default=str), section)
        target = None if opensim_folder is None else (str(opensim_folder), f"{stems[rel]}_trial{int(trial)}")
        trial_units.append((unit_id, key, (payload, trial_config, target)))
    group_of_recording = search_groups(activation_table)
    results = run_units("trial", trial_units, stages.trial_unit, executor=executor, cache=cache, progress=progress,
                         counts=counts, group_of=lambda unit_id: group_of_recording[unit_id.rsplit("#", 1)[0]],
                         group_function=_trials_of_group, keep=keep, before=before)
    return results, trial_units


def _model_surface(model_options: dict):
    """The fast torque evaluator of the model of a ``[model]`` section
    (:func:`synergysim.protocol.fast.torque_surface`, built on this thread's model,
    :func:`stages.knee_model`)."""
    from synergysim.protocol.fast import torque_surface

    return torque_surface(stages.knee_model(model_options))


def _warm_model(model_options: dict, surface=None) -> None:
    """Build the model of a ``[model]`` section, as the trial units will on this worker (cached
    per thread, :func:`stages.knee_model`), with ``surface`` as its fast torque evaluator (the
    tables of :func:`_model_surface`, built on another worker for the same options), else built here."""
    model = stages.knee_model(model_options)
    if surface is not None and surface.model is not model:  # a copy sent from another worker
        surface.model = model  # its tables are this model's (the same options): its own model, not the copy's
        model.cached("surface", lambda: surface)
    _model_surface(model_options)


#: At most this many of a subject's recordings have their trials computed in one call, their GA
#: runs batched together: 4 recordings in one call cost about 0.7x of a call each (bench_fitness,
#: issue 22), and a call is one task of a worker, so a few per subject keep two workers busy to the end.
RECORDINGS_PER_SEARCH = 4


def search_groups(activation_table) -> dict[str, str]:
    """The group each recording's trial units are computed in: ``recording -> group``, the
    subject's recordings (one model per subject: the generic one or its calibrated one) in their
    order, :data:`RECORDINGS_PER_SEARCH` at most per group. Each trial's result does not depend on
    its group (its runs keep their own seeds, :func:`stages.trials_unit`)."""
    groups = {}
    pairs = activation_table[["subject", "recording"]].drop_duplicates()
    for subject, part in pairs.groupby(pairs["subject"].astype(str), sort=True):
        recordings = sorted(part["recording"].astype(str))
        for index, recording in enumerate(recordings):
            groups[recording] = f"{subject}/{index // RECORDINGS_PER_SEARCH}"
    return groups


def _trials_of_group(arguments) -> list[dict]:
    """The trial units of a group of recordings (``[(payload, config, OpenSim files' target),
    ...]``, one subject, one model) in one call (:func:`stages.trials_unit`: its searches batched)."""
    return stages.trials_unit([payload for payload, _, _ in arguments], arguments[0][1],
                              opensim_targets=[target for _, _, target in arguments])


#: The measured columns of the trials table that the torques table repeats.
MEASURED_COLUMNS = ("measured_torque_nm", "measured_angle_deg")


def _with_measured(torques: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """The torques table with each trial's measured torque and angle beside (when the study has them)."""
    columns = [c for c in MEASURED_COLUMNS if c in trials.columns]
    if not columns or torques.empty:
        return torques
    measured = trials[["recording", "trial", *columns]]
    return torques.merge(measured, on=["recording", "trial"], how="left", sort=False)


def files_of_model(model_options: dict) -> dict[str, str]:
    """The files a ``[model]`` section names (the ``.osim`` model, a muscle-map TOML): path -> sha256
    (what the model units depend on besides the options; a missing file is left to the model to report)."""
    files = {}
    for key in ("path", "muscle_map"):
        value = model_options.get(key)
        if isinstance(value, str) and value and Path(value).is_file():
            files[value] = file_sha256(value)
    return files


def _opensim_stems(recordings: list[str]) -> dict[str, str]:
    """Recording id -> the stem of its trials' OpenSim files: the file's own stem
    (``p1_60deg``; ``book_Sheet_2`` for the sheet ``Sheet 2`` of ``book.xlsx``), or its path with
    ``__`` for ``/`` where two recordings share a stem."""
    def parts(rid):
        file, _, sheet = rid.partition("[")
        sheet = re.sub(r"[^A-Za-z0-9_.-]+", "_", sheet[:-1]) if sheet.endswith("]") else ""
        return Path(file).with_suffix(""), (f"_{sheet}" if sheet else "")

    stems = {rel: parts(rel)[0].name + parts(rel)[1] for rel in recordings}
    shared = {stem for stem in stems.values() if list(stems.values()).count(stem) > 1}
    return {rel: (parts(rel)[0].as_posix().replace("/", "__") + parts(rel)[1] if stem in shared else stem)
            for rel, stem in stems.items()}
