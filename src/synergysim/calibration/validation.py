"""Cross-validation of a subject's calibration: held-out trials predicted from their EMG.

- ``leave-one-angle-out``: one fold per knee angle; the leg is calibrated on the other angles'
  trials and predicts the held-out angle's trials (the torque-angle curve extrapolated or
  interpolated to an angle it has not seen);
- ``leave-one-trial-out``: one fold per trial.

Each fold is a fresh calibration (same options, started from the generic model like the full one,
so nothing of the held-out trials leaks into it; with ``parameters="auto"`` each fold chooses its
own set from its trials, never a richer one than the whole subject's), and the held-out trials'
torques are computed by
OpenSim on that fold's calibrated leg. Beside them, the uncalibrated generic model's torques of the
same trials (from the study's activations) show what the calibration gains.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from synergysim.calibration.evaluator import LegEvaluator
from synergysim.calibration.fit import (
    CalibrationTrials, active_torques, calibrate, choose_parameters, fit_metrics, generic_prediction,
)
from synergysim.errors import InputError, check_option

CV_SCHEMES = ("leave-one-angle-out", "leave-one-trial-out", "none")


def folds(data: CalibrationTrials, scheme: str) -> list[np.ndarray]:
    """Boolean masks of the held-out trials of each fold."""
    check_option("cv", scheme, CV_SCHEMES)
    if scheme == "none":
        return []
    if scheme == "leave-one-trial-out":
        return [np.arange(len(data)) == i for i in range(len(data))]
    angles = data.distinct_angles()
    if len(angles) < 2:
        raise InputError(data.subject, f"leave-one-angle-out needs trials at 2 knee angles or more; this subject has "
                                       f"{len(angles)} ({', '.join(f'{a:g}' for a in angles)} deg)")
    edges = np.array(angles)
    # each trial to its distinct angle (conditions within DISTINCT_ANGLE_DEG merge)
    index = np.array([int(np.argmin(np.abs(edges - a))) for a in data.condition_angle_deg])
    return [index == k for k in range(len(edges))]


def cross_validate(model, data: CalibrationTrials, scheme: str, *, evaluator: LegEvaluator | None = None,
                   **options) -> tuple[pd.DataFrame, dict]:
    """Held-out predictions of every trial and their metrics.

    Parameters
    ----------
    model : KneeModel
        The generic model.
    data : CalibrationTrials
    scheme : {"leave-one-angle-out", "leave-one-trial-out", "none"}
    **options
        Passed to :func:`synergysim.calibration.fit.calibrate` (``parameters``, ``strength``,
        ``lengths``, ``fit_lengths``, ``fit_emg``, ``gains``, ``groups``).

    Returns
    -------
    predictions : DataFrame
        One row per trial: ``recording``, ``subject``, ``trial``, ``knee_angle_deg``, ``angle_deg``,
        ``measured_nm``, ``predicted_nm`` (OpenSim, the fold's leg), ``generic_nm``, ``fold``
        ("cv") and ``held_out`` (the fold's name, e.g. "60 deg").
    metrics : dict
        ``{"r2", "rmse_nm", "rmse_pct", "bias_nm", "n", "generic": {same}, "scheme", "folds"}``
        (RMSE in % of the subject's peak measured torque).
    """
    from synergysim.model.calibrated import scaled_knee_model

    masks = folds(data, scheme)
    if not masks:
        return pd.DataFrame(), {"scheme": scheme, "folds": 0}
    evaluator = evaluator or LegEvaluator(model, data.angle_deg)
    if options.get("parameters", "auto") == "auto" and "richest" not in options:
        choice_options = {k: v for k, v in options.items() if k in (
            "parameters", "strength", "lengths", "fit_lengths", "fit_emg", "gains", "groups")}
        whole = choose_parameters(model, data, evaluator=evaluator, **choice_options)
        # the folds calibrate the same groups as the whole subject, with no richer a set
        options = {**options, "richest": whole.name, "groups": whole.groups}
    predicted = np.full(len(data), np.nan)
    held = [""] * len(data)
    with tempfile.TemporaryDirectory(prefix="synergysim-cv-") as folder:
        for k, mask in enumerate(masks):
            training = data.subset(~mask)
            testing = data.subset(mask)
            try:
                fold = calibrate(model, training, opensim_check=False, evaluator=evaluator, **options)
            except InputError as error:
                name = _fold_name(scheme, testing)
                raise InputError(data.subject, f"cross-validation fold without {name}: {error.reason}") from None
            leg = scaled_knee_model(model, fold.muscle_scales, Path(folder) / f"fold{k}.osim")
            predicted[mask] = active_torques(leg, testing.angle_deg, fold.activations(testing.emg))
            for i in np.flatnonzero(mask):
                held[i] = _fold_name(scheme, testing)
    generic = generic_prediction(evaluator, data)
    table = pd.DataFrame({
        "recording": data.recording, "subject": data.subject, "trial": data.trial,
        "knee_angle_deg": data.condition_angle_deg, "angle_deg": data.angle_deg, "measured_nm": data.torque_nm,
        "predicted_nm": predicted, "generic_nm": generic, "fold": "cv", "held_out": held})
    metrics = {**fit_metrics(data.torque_nm, predicted, peak_nm=data.peak_nm),
               "generic": fit_metrics(data.torque_nm, generic, peak_nm=data.peak_nm),
               "scheme": scheme, "folds": len(masks)}
    return table, metrics


def _fold_name(scheme: str, testing: CalibrationTrials) -> str:
    if scheme == "leave-one-trial-out":
        return f"{testing.recording[0]} trial {int(testing.trial[0])}"
    return f"{testing.distinct_angles()[0]:g} deg"


__all__ = ["CV_SCHEMES", "cross_validate", "folds"]
