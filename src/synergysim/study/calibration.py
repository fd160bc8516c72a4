"""The calibration of a study's subjects: the ``[calibration]`` stage of a run and ``synergysim calibrate``.

The science is :mod:`synergysim.calibration`'s; this module gathers a study's tables (trials with
their measured torque, activations), calibrates each subject, cross-validates, and turns the
answers into plain rows and bytes (the calibrated ``.osim``) a run caches and writes.

When it runs (``[calibration] enabled``):

- ``"auto"`` (the default): when some recording of the study has a dynamometer torque in N·m
  (``measured_torque_nm``), or ``normative = true``; a study without a torque channel runs exactly
  as without calibration (the same tables and results);
- ``"on"``: always; a study without a usable torque is an error (unless ``normative``);
- ``"off"``: never.

With calibration, each calibrated subject's torques and searches use its calibrated OpenSim model
and its calibrated activations (the EMG gains and shape factor applied to the study's normalised
EMG); a subject that cannot be calibrated (no torque, too few trials or angles, a flagged torque
channel) keeps the generic model, and the reason is in the run's notes and the report.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from synergysim.errors import InputError

#: The ``[calibration]`` section's own options (see :mod:`synergysim.study.config`).
CALIBRATION_DEFAULTS = {
    "enabled": "auto", "cv": "leave-one-angle-out", "normative": False, "body_mass_kg": None, "sex": "male",
    "strength": "groups", "lengths": "groups", "fit_emg": True, "parameters": "auto", "gains": "relative",
    "groups": "auto",
}
ENABLED_CHOICES = ("auto", "on", "off")
#: Tables a calibrated run adds.
CALIBRATION_TABLES = ("calibration_parameters", "calibration_fit", "calibration_predictions")
PARAMETER_COLUMNS = ["subject", "model", "name", "kind", "targets", "value", "ci95_low", "ci95_high", "sd", "identified",
                     "bound_hit", "at_bound", "confounded_with", "relative_to", "generic", "low", "high", "source"]
FIT_COLUMNS = ["subject", "model", "parameter_set", "parameter_set_reason", "n_trials", "peak_nm", "r2", "rmse_nm",
               "rmse_pct", "bias_nm", "noise_sd_nm", "cv", "cv_r2", "cv_rmse_nm", "cv_rmse_pct", "cv_bias_nm", "generic_r2",
               "generic_rmse_nm", "generic_rmse_pct", "generic_bias_nm", "bounds_hit", "confounded", "notes", "seconds",
               "evaluator_max_difference_nm", "osim"]
PREDICTION_COLUMNS = ["recording", "subject", "knee_angle_deg", "angle_deg", "trial", "measured_nm", "predicted_nm",
                      "generic_nm", "fold", "held_out"]


def has_torque(trials: pd.DataFrame) -> bool:
    """Whether any trial of the table has a measured torque in N·m."""
    return "measured_torque_nm" in trials.columns and bool(np.isfinite(trials["measured_torque_nm"].astype(float)).any())


def calibration_mode(options: dict, trials: pd.DataFrame, *, task=None) -> str:
    """``"off"``, ``"dynamometer"`` or ``"normative"`` for a ``[calibration]`` section and trials
    table. On another ``task`` than the knee extension (:class:`synergysim.task.Task`) the
    calibration's groups are by function (agonists, antagonists); the normative curve (Šarabon et
    al. 2021) is the knee extension's, so ``normative`` there is an InputError."""
    enabled = options.get("enabled", "auto")
    fit_options(options)  # a bad group name is refused before anything is read
    if enabled not in ENABLED_CHOICES:
        raise InputError("[calibration] enabled", f"allowed values are {', '.join(map(repr, ENABLED_CHOICES))}, "
                                                  f"but got {enabled!r} instead")
    if enabled == "off":
        return "off"
    check_normative_task(options, task)
    if options.get("normative"):
        return "normative"
    if has_torque(trials):
        return "dynamometer"
    if enabled == "on":
        units = sorted(set(trials.get("measured_torque_unit", pd.Series(dtype=str)).dropna().astype(str)))
        said = f" (torque channels in {', '.join(units)}: give [reading] torque_nm_per_unit)" if units else ""
        raise InputError("[calibration] enabled", "calibration is on but no recording has a dynamometer torque in N·m"
                                                  f"{said}; or set normative = true")
    return "off"


def check_normative_task(options: dict, task) -> None:
    """InputError naming ``[calibration] normative`` when it is asked for on another task than the
    knee extension (the normative values of Šarabon et al. 2021 are the knee extension's)."""
    if options.get("normative") and task is not None and not (task.is_knee and task.positive == "extension"):
        raise InputError("[calibration] normative", f"the normative values (Šarabon et al. 2021) are the knee "
                                                    f"extension's, not the {task.joint}'s {task.positive}: calibrate "
                                                    "against a dynamometer, or set normative = false")


def body_mass(options: dict, subject: str, model_options: dict | None = None) -> float:
    """The body mass (kg) used for a subject's normative curve: ``[calibration] body_mass_kg`` (a
    number, or a table subject -> kg), else the built model's body mass (``[model] mass_kg``, or
    the parameter table's reference body mass, gait2392's 75.16 kg). A user model's body mass is
    not known: it must be given."""
    from synergysim.model import load_parameters

    given = options.get("body_mass_kg")
    if isinstance(given, dict):
        given = given.get(str(subject))
    model_options = model_options or {}
    if given is None:
        if model_options.get("path"):
            raise InputError("[calibration] body_mass_kg", f"give subject {subject}'s body mass for the normative curve "
                                                           "(a user model does not say it)")
        if model_options.get("mass_kg") is not None:
            return float(model_options["mass_kg"])
        return float(load_parameters(model_options.get("parameters") or None)["model"]["reference_body_mass_kg"])
    if isinstance(given, bool) or not isinstance(given, (int, float)) or not math.isfinite(float(given)):
        raise InputError("[calibration] body_mass_kg", f"expected a body mass in kg, got {given!r}")
    return float(given)


def fit_options(options: dict) -> dict:
    """The keyword arguments of :func:`synergysim.calibration.calibrate` from a ``[calibration]``
    section (``parameters``, ``gains``, ``groups``, ``strength``, ``lengths``, ``fit_emg``); an
    unknown group is an InputError naming ``[calibration] groups``."""
    from synergysim.calibration.parameters import FUNCTIONAL_GROUPS, MUSCLE_GROUPS

    groups = options.get("groups", "auto")
    if groups == "auto" or groups is None:
        groups = None
    else:
        groups = [groups] if isinstance(groups, str) else list(groups)
        names = (*MUSCLE_GROUPS, *FUNCTIONAL_GROUPS)
        unknown = [g for g in groups if g not in names]
        if unknown or not groups:
            raise InputError("[calibration] groups", f"allowed values are \"auto\" or a list of {', '.join(map(repr, names))} "
                                                     f"(the knee extension's groups, or another task's by function), but "
                                                     f"got {options.get('groups')!r}")
    return {"parameters": options.get("parameters", "auto"), "gains": options.get("gains", "relative"), "groups": groups,
            "strength": options.get("strength", "groups"), "lengths": options.get("lengths", "groups"),
            "fit_emg": bool(options.get("fit_emg", True))}


def _model_label(mode: str, sex: str | None = None, mass: float | None = None) -> str:
    if mode == "normative":
        return f"normative (Šarabon et al. 2021, adult {'men' if sex == 'male' else 'women'}, {mass:.1f} kg)"
    return "calibrated to the dynamometer"


def _rows(calibration, subject, label) -> list[dict]:
    return [{"subject": subject, "model": label, **row} for row in calibration.parameters]


def calibrate_subjects(activations: pd.DataFrame, trials: pd.DataFrame, model, options: dict, *, mode: str,
                       strict: bool = False, progress=None, osim_folder: str = "calibration/",
                       model_options: dict | None = None) -> dict:
    """Calibrate every subject of the tables.

    Parameters
    ----------
    activations, trials : DataFrame
        The study's long activation table and trials table (with measured columns).
    model : KneeModel
        The generic model.
    options : dict
        The ``[calibration]`` section.
    mode : {"dynamometer", "normative"}
    strict : bool, default=False
        Raise the first subject's :class:`InputError` (``synergysim calibrate``) instead of
        recording it in ``failures`` (a run, which goes on with the generic model).
    osim_folder : str, default="calibration/"
        Where the output folder keeps the ``.osim`` files (the fit table's ``osim`` column).
    model_options : dict, optional
        The ``[model]`` section ``model`` was built from (the body mass of a normative curve).

    Returns
    -------
    dict
        ``mode``, ``subjects`` (subject -> ``model`` label, ``osim`` bytes, ``gains`` {channel:
        gain}, ``shape_factor``, ``notes``, ``fit``, ``cv``), the rows of the three tables
        (``parameters``, ``fit``, ``predictions``) and ``failures`` (subject -> reason).
    """
    from synergysim.calibration import calibrate, calibration_trials, cross_validate
    from synergysim.calibration.normative import calibrate_normative
    from synergysim.calibration.parameters import model_channels

    subjects = sorted(activations["subject"].dropna().astype(str).unique())
    out = {"mode": mode, "subjects": {}, "parameters": [], "fit": [], "predictions": [], "failures": {}}
    fitting = fit_options(options)
    channels = model_channels(model)
    cv = options.get("cv", "none")
    normative_cache: dict = {}
    with tempfile.TemporaryDirectory(prefix="synergysim-calibrate-") as folder:
        for subject in subjects:
            started = time.perf_counter()
            path = Path(folder) / f"{subject}.osim"
            try:
                if mode == "normative":
                    mass = body_mass(options, subject, model_options)
                    sex = options.get("sex", "male")
                    label = _model_label(mode, sex, mass)
                    key = (round(mass, 6), sex)
                    if key not in normative_cache:
                        normative_cache[key] = calibrate_normative(model, mass, sex=sex, subject=subject,
                                                                   osim_path=path)
                    calibration = normative_cache[key]
                    # the normative values it was fitted to (fold "normative": no trial of the study)
                    predictions = calibration.predictions.assign(subject=subject, held_out="", fold="normative")
                    cv_metrics = None
                else:
                    label = _model_label(mode)
                    data = calibration_trials(activations, trials, subject=subject, channels=channels)
                    calibration = calibrate(model, data, osim_path=path, **fitting)
                    predictions = calibration.predictions.assign(held_out="")
                    cv_metrics = None
                    if cv != "none":
                        try:
                            cv_table, cv_metrics = cross_validate(model, data, cv, **fitting)
                        except InputError as error:
                            if strict:
                                raise
                            calibration.notes.append(f"{cv} cross-validation not done: {error.reason}")
                            if progress is not None:
                                progress.warn(f"subject {subject}: {calibration.notes[-1]}")
                        else:
                            predictions = pd.concat([predictions, cv_table], ignore_index=True)
            except InputError as error:
                if strict:
                    raise
                out["failures"][subject] = f"{error.source}: {error.reason}" if error.source != subject else error.reason
                if progress is not None:
                    progress.warn(f"subject {subject} not calibrated: {out['failures'][subject]}")
                continue
            osim = Path(calibration.osim_path).read_bytes()
            gains = dict(zip(channels, (float(g) for g in calibration.gains)))
            fit = calibration.fit
            out["subjects"][subject] = {"model": label, "osim": osim, "gains": gains,
                                        "shape_factor": float(calibration.shape_factor), "notes": calibration.notes,
                                        "fit": fit, "cv": cv_metrics,
                                        "parameters": calibration.parameter_summary(),
                                        "parameter_set": calibration.parameter_set,
                                        "parameter_set_reason": calibration.parameter_set_reason,
                                        "confounded": calibration.confounded}
            out["parameters"].extend(_rows(calibration, subject, label))
            generic = (cv_metrics or {}).get("generic") or _generic_metrics(calibration)
            out["fit"].append({
                "subject": subject, "model": label, "parameter_set": calibration.parameter_set,
                "parameter_set_reason": calibration.parameter_set_reason, "n_trials": int(fit["n"]),
                "peak_nm": fit["peak_nm"], "r2": fit["r2"], "rmse_nm": fit["rmse_nm"], "rmse_pct": fit["rmse_pct"],
                "bias_nm": fit["bias_nm"], "noise_sd_nm": calibration.optimiser.get("noise_sd_nm", float("nan")),
                "cv": cv if mode != "normative" else "none",
                **{f"cv_{k}": (cv_metrics or {}).get(k, float("nan")) for k in ("r2", "rmse_nm", "rmse_pct", "bias_nm")},
                **{f"generic_{k}": generic.get(k, float("nan")) for k in ("r2", "rmse_nm", "rmse_pct", "bias_nm")},
                "bounds_hit": "; ".join(calibration.bounds_hit),
                "confounded": "; ".join(pair["text"] for pair in calibration.confounded),
                "notes": "\n".join(calibration.notes),  # one per line, as in extras.json and the report
                "seconds": time.perf_counter() - started,
                "evaluator_max_difference_nm": fit.get("evaluator_max_difference_nm", float("nan")),
                "osim": f"{osim_folder}{subject}.osim"})
            for row in predictions.to_dict(orient="records"):
                out["predictions"].append({k: row.get(k) for k in PREDICTION_COLUMNS})
    return out


def _generic_metrics(calibration) -> dict:
    from synergysim.calibration import fit_metrics

    table = calibration.predictions
    return fit_metrics(table["measured_nm"], table["generic_nm"], peak_nm=calibration.fit.get("peak_nm"))


def calibrated_activations(group: pd.DataFrame, subject_calibration: dict) -> dict[str, float]:
    """A trial's activations through the subject's calibrated EMG mapping (gains, shape factor A)
    from its rows of the activation table (``muscle``, ``feature``, ``reference``, ``activation``);
    muscles the calibration has no gain for keep their activation."""
    from synergysim.calibration import activation_from_emg

    gains = subject_calibration["gains"]
    shape = subject_calibration["shape_factor"]
    out = {}
    for muscle, feature, reference, activation in zip(group["muscle"], group["feature"], group["reference"],
                                                      group["activation"]):
        muscle = str(muscle)
        if muscle in gains and np.isfinite(feature) and np.isfinite(reference) and reference > 0:
            e = max(float(feature) / float(reference), 0.0)
            out[muscle] = float(activation_from_emg(np.array([e]), np.array([gains[muscle]]), shape)[0])
        else:
            out[muscle] = float(activation)
    return out


def tables(result: dict | None) -> dict[str, pd.DataFrame]:
    """The calibration tables of a :func:`calibrate_subjects` result (empty when None)."""
    if result is None:
        return {}
    return {
        "calibration_parameters": pd.DataFrame(result["parameters"], columns=PARAMETER_COLUMNS),
        "calibration_fit": pd.DataFrame(result["fit"], columns=FIT_COLUMNS),
        "calibration_predictions": pd.DataFrame(result["predictions"], columns=PREDICTION_COLUMNS),
    }


def json_document(result: dict) -> dict:
    """The ``synergysim calibrate --json`` document: ``subjects`` (``subject``, ``parameters`` (name
    -> {``value``, ``ci95`` [lo, hi], ``identified``, ``bound_hit``}, and ``confounded_with``,
    ``relative_to`` when set), ``parameter_set`` and ``parameter_set_reason``, ``confounded`` (the
    pairs that trade off), ``fit`` {r2, rmse_nm, ...}, ``cv`` {r2, rmse_nm, ...}, and ``model``,
    ``osim``, ``bounds_hit``, ``notes``)
    and ``predictions`` (``recording``, ``subject``, ``knee_angle_deg``, ``trial``, ``measured_nm``,
    ``predicted_nm``, ``fold``; and ``uncalibrated_nm``) of the study's trials (a normative
    calibration, fitted to no trial, has none)."""
    fits = {row["subject"]: row for row in result["fit"]}
    subjects = []
    for subject, entry in result["subjects"].items():
        row = fits[subject]
        cv = entry["cv"]
        subjects.append({
            "subject": subject,
            "parameters": entry["parameters"],
            "parameter_set": entry.get("parameter_set", ""), "parameter_set_reason": entry.get("parameter_set_reason", ""),
            "confounded": entry.get("confounded", []), "notes": list(entry.get("notes", [])),
            "fit": {"r2": row["r2"], "rmse_nm": row["rmse_nm"], "rmse_pct": row["rmse_pct"], "bias_nm": row["bias_nm"],
                    "n": row["n_trials"]},
            "cv": None if cv is None else {"r2": cv["r2"], "rmse_nm": cv["rmse_nm"], "rmse_pct": cv["rmse_pct"],
                                           "bias_nm": cv["bias_nm"], "scheme": cv["scheme"],
                                           "uncalibrated": {k: cv["generic"][k] for k in ("r2", "rmse_nm", "rmse_pct",
                                                                                          "bias_nm")}},
            "model": entry["model"], "osim": row["osim"], "bounds_hit": [t for t in row["bounds_hit"].split("; ") if t],
        })
    predictions = [{"recording": p["recording"], "subject": p["subject"], "knee_angle_deg": p["knee_angle_deg"],
                    "trial": int(p["trial"]), "measured_nm": p["measured_nm"], "predicted_nm": p["predicted_nm"],
                    "fold": p["fold"], "uncalibrated_nm": p["generic_nm"]} for p in result["predictions"]
                   if p["fold"] in ("fit", "cv")]
    return {"subjects": subjects, "predictions": predictions}


def calibrate_study(path, config=None, *, out, cv: str | None = None, normative: bool | None = None,
                    progress="none") -> dict:
    """Calibrate every subject of a study folder and write the results (``synergysim calibrate``).

    The study is read, its trials localised and activations computed as a run does (the
    ``reading``, ``trials``, ``activations`` and ``model`` sections of ``config``), each trial's
    torque measured, then each subject calibrated (``[calibration]``; ``cv`` and ``normative``
    override it). Any problem is an :class:`InputError` naming the file, subject or option: an
    unreadable recording, a study without a torque in N·m (without ``normative``), a flagged
    torque channel, a subject with too few trials or angles.

    Writes into ``out``: ``<subject>.osim`` (the calibrated model), the tables
    ``calibration_parameters``, ``calibration_fit``, ``calibration_predictions`` (Parquet and CSV),
    ``calibration.json`` (the document returned) and ``measured_vs_predicted.png``.

    Returns
    -------
    dict
        :func:`json_document`.
    """
    from synergysim.report.figures import calibration_figure, figure_png, task_labels
    from synergysim.study import stages
    from synergysim.study.config import as_config, merge_config
    from synergysim.study.progress import Progress
    from synergysim.study.store import atomic_write_bytes, atomic_write_json, write_table
    from synergysim.task import table_for_joint

    config = as_config(config)
    changes = {k: v for k, v in (("cv", cv), ("normative", normative)) if v is not None}
    if changes:
        config = merge_config(config, {"calibration": changes}, source="options")
    task = stages.study_task(config["model"])
    check_normative_task(config["calibration"], task)  # refused before anything is read
    root = Path(path)
    if not root.is_dir():
        raise InputError(root, "the study folder does not exist" if not root.exists() else "the study must be a folder")
    files = stages.find_recordings(root)
    if not files:
        raise InputError(root, f"no recording files found (looked for {', '.join(stages.recording_extensions())})")
    progress = progress if isinstance(progress, Progress) else Progress(progress)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(out, f"cannot create the output folder: {error.strerror or error}") from None
    recording_config = stages.recording_config(config)
    good = {}  # recording id (file.xlsx[Sheet] for a sheet) -> its rows
    progress.stage("recording", len(files))
    for file in files:
        relative = file.relative_to(root).as_posix()
        value = stages.recording_unit(str(file), str(root), recording_config)
        for part in value.get("recordings") or [{"id": relative, **value}]:
            if "failure" in part:
                raise InputError(part["id"], f"{part['failure']['stage']}: {part['failure']['reason']}")
            good[part["id"]] = part
        progress.advance("recording", relative, "read")
    activations = stages.study_activations([v["activity"] for v in good.values()], config, where=str(root))
    trials = pd.DataFrame([row for v in good.values() for row in v["trials"]])
    options = config["calibration"]
    if options.get("normative"):
        mode = "normative"
    elif has_torque(trials):
        mode = "dynamometer"
    else:
        units = sorted(set(trials.get("measured_torque_unit", pd.Series(dtype=str)).dropna().astype(str)))
        said = (f"its torque channels are {', '.join(units)} (give --torque-scale N·m per unit)" if units else
                "no recording has a torque channel (a Torque column, or a channel mapped to torque)")
        normative = "; or calibrate to normative values (--normative)" if task.is_knee and task.positive == "extension" \
            else f" (the {task.joint}'s {task.positive} has no normative values to calibrate to)"
        raise InputError(root, f"nothing to calibrate against: {said}{normative}")
    model = stages.knee_model(config["model"])
    result = calibrate_subjects(activations["table"], trials, model, options, mode=mode, strict=True,
                                progress=progress, osim_folder="", model_options=config["model"])
    for subject, entry in result["subjects"].items():
        atomic_write_bytes(out / f"{subject}.osim", entry["osim"])
    for name, table in tables(result).items():  # the angle column named by the task's joint
        write_table(out, name, table_for_joint(table, task.joint))
    figure = calibration_figure(tables(result)["calibration_predictions"], tables(result)["calibration_fit"],
                                labels=task_labels(config))
    if figure is not None:
        atomic_write_bytes(out / "measured_vs_predicted.png", figure_png(figure, dpi=int(config["report"]["dpi"])))
    document = json_document(result)
    atomic_write_json(out / "calibration.json", document)
    progress.close()
    return document


__all__ = ["CALIBRATION_DEFAULTS", "CALIBRATION_TABLES", "ENABLED_CHOICES", "body_mass", "calibrate_study",
           "calibrate_subjects", "check_normative_task", "fit_options",
           "calibrated_activations", "calibration_mode", "has_torque", "json_document", "tables"]
