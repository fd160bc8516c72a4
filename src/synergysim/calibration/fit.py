"""Per-subject calibration: the leg's parameters fitted to the dynamometer's torques.

The model of a trial's torque (what ``measured_torque_nm``, plateau minus rest, measures):

``T(trial) = T_muscles(angle, a) - T_muscles(angle, 0)``, ``a = (exp(A u) - 1) / (exp(A) - 1)``,
``u = clip(gain * e, 0, 1)``

with ``e`` the trial's normalised EMG per channel (the study's activation before clipping),
``T_muscles`` the Thelen2003 muscles' knee torque with the scaled maximal isometric forces,
optimal fibre lengths and tendon slack lengths (:mod:`synergysim.calibration.parameters`). The
fit minimises, with scipy's bounded trust-region least squares (``least_squares``, method
``"trf"``), the torque residuals in units of :data:`TORQUE_UNIT_FRACTION` of the subject's peak
measured torque plus the regularising term towards the generic model, on the fast evaluator
(:class:`~synergysim.calibration.evaluator.LegEvaluator`); the fitted leg is then built in
OpenSim (:func:`synergysim.model.scaled_knee_model`) and every trial's torque recomputed there
(:func:`synergysim.protocol.isometric_knee_torque`): the fit reported is OpenSim's. Every
model-vs-measured comparison (the fit, the cross-validation, the uncalibrated model beside them)
is of like with like: the model's **active** torque (at the trial's activations minus at rest in
the same posture) against the measured plateau minus rest.

**Which parameters** (``parameters="auto"``, the default; :func:`choose_parameters`): from what
the trials can support.

- Groups: a muscle group is calibrated only when the trials load it: its torque in the generic
  model (its channels' activations alone, minus rest) reaches :data:`GROUP_LOAD_FRACTION` of the
  subject's peak measured torque in some trial; the others keep the generic model's values (in
  knee-extension trials the hamstrings' and triceps surae's co-activation gives a few N·m, which
  says nothing of their strength). ``groups=`` (``[calibration] groups``) names them instead.
- The set: the richest of :data:`PARAMETER_SETS` (strength + fibre and tendon slack lengths +
  relative EMG gains + shape factor; without the shape factor; without the gains; strength with
  gains; strength only) whose parameters have at least :data:`TRIALS_PER_PARAMETER` usable trials
  each, lengths only with trials at :data:`MIN_ANGLES_FOR_LENGTHS` distinct angles or more;
  ``fit_lengths=False`` / ``fit_emg=False`` leave those out. ``parameters=`` (``[calibration]
  parameters``) names a set instead. The result says which set was fitted and why
  (:attr:`Calibration.parameter_set`, :attr:`Calibration.parameter_set_reason`).
- Regularisation: the term towards the generic model (:data:`~synergysim.calibration.parameters.PRIOR_WIDTH`).

**Weighting and intervals** (:func:`parameter_intervals`). The first fit weights the torque
residuals by :data:`TORQUE_UNIT_FRACTION` of the peak; the scatter of its residuals gives the
trials' torque noise ``s² = SSR / (n - p)`` (n trials, p parameters), and the fit is repeated with
the residuals weighted by ``s``, so that the regularising term counts as much as it should against
data of that scatter. The 95 % interval of each parameter is then from the fit's curvature: the
covariance ``C = (JᵀJ / s² + W⁻²)⁻¹`` with J the Jacobian of the torques over the parameters at
the optimum (central differences on the fast evaluator) and W the regularising widths (a Laplace,
or Gauss-Newton, approximation of the regularised least-squares fit), and ``value ± t(0.975, n -
p) √C_ii``, clipped to the bounds. A parameter is **identified** when its interval's half-width is
at most :data:`IDENTIFIED_HALF_WIDTH` of its value (of its bound width for the shape factor,
whose value may be 0), it is not on a bound, and it is not **confounded**: its correlation with
another fitted parameter (from ``C``) is beyond :data:`CONFOUNDED_R` in magnitude, as optimal
fibre and tendon slack length, or a strength and one EMG gain, can be; or it is a strength whose
multiple correlation with its group's EMG gains together is beyond it (a strength trades off with
all the gains of its channels at once, which no single pair shows). Each such set is reported
(:attr:`Calibration.confounded`) with the combination of its parameters that the torques do fix
(the least uncertain direction of their covariance in log terms, as a product of powers:
``x1 · x2^c2 · ...``) and its interval. Without residual degrees of freedom (n ≤ p, e.g. the three normative values) there
is no interval and nothing is called identified.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from synergysim.calibration.evaluator import LegEvaluator
from synergysim.calibration.parameters import (
    AT_BOUND_FRACTION, PRIOR_WIDTH, STRENGTH_RELATIVE_TO, Parameter, activation_from_emg, model_channels, parameter_set,
)
from synergysim.errors import InputError, check_option
from synergysim.recording import CANONICAL_MUSCLES

#: Torque residuals are in units of this fraction of the subject's peak measured torque (about the
#: trial-to-trial scatter of maximal isometric knee torque against its EMG), which sets their
#: weight against the regularising term.
TORQUE_UNIT_FRACTION = 0.05
#: Fewest usable trials a calibration takes.
MIN_TRIALS = 3
#: Fewest distinct knee angles (more than :data:`DISTINCT_ANGLE_DEG` apart) that can place the
#: torque-angle curve, i.e. fit the fibre and tendon slack lengths (two per group).
MIN_ANGLES_FOR_LENGTHS = 3
DISTINCT_ANGLE_DEG = 5.0
#: Trial flags that keep a trial out of the calibration, and recording flags that refuse it.
EXCLUDING_FLAGS = ("saturated", "flat")
#: A parameter is identified when its 95 % interval's half-width is at most this fraction of its
#: value (issue 18's bar), it is off its bounds and not confounded.
IDENTIFIED_HALF_WIDTH = 0.10
#: Two fitted parameters whose correlation (from the fit's covariance) is beyond this in magnitude,
#: or a strength and its group's EMG gains (multiple correlation), trade off: the torques fix a
#: combination of them, not each.
CONFOUNDED_R = 0.9
#: The interval's level.
CI_LEVEL = 0.95
#: ``parameters="auto"``: the richest set with at least this many usable trials per parameter
#: (synergysim's choice: with fewer, the leave-one-angle-out folds of a 4-angle design have 75 % of
#: them, and the interval of each parameter rests on few residual degrees of freedom).
TRIALS_PER_PARAMETER = 3
#: A group is calibrated by ``parameters="auto"`` when its generic torque reaches this fraction of
#: the subject's peak measured torque in some trial (synergysim's choice, see the module's text).
GROUP_LOAD_FRACTION = 0.10
#: The parameter sets, richest first: name -> (fibre and tendon slack lengths, EMG gains, shape factor).
PARAMETER_SETS: dict[str, tuple[bool, bool, bool]] = {
    "strength+lengths+gains+shape": (True, True, True),
    "strength+lengths+gains": (True, True, False),
    "strength+lengths": (True, False, False),
    "strength+gains+shape": (False, True, True),
    "strength+gains": (False, True, False),
    "strength": (False, False, False),
}
PARAMETER_CHOICES = ("auto", *PARAMETER_SETS)
REFUSING_FLAGS = ("unscaled", "flexion-positive")


@dataclass
class CalibrationTrials:
    """One subject's calibration trials, as arrays (n trials).

    ``emg`` (n, c) normalised EMG in the model's channel order (CANONICAL_MUSCLES, the knee's seven,
    by default; 0 for a channel not recorded); ``activations`` (n, c) the study's activations
    (clipped), which drive the generic model;
    ``angle_deg`` the knee angle of each trial (measured when the recording has an angle channel,
    else the condition's); ``torque_nm`` measured torque (plateau - rest, extension positive);
    ``torque_sd_nm`` (optional) each torque's known uncertainty (standard deviation, N·m), e.g. of a
    normative value: the residuals are weighted by it instead of by the scatter of the fit.
    """

    subject: str
    recording: list[str]
    trial: np.ndarray
    condition_angle_deg: np.ndarray
    angle_deg: np.ndarray
    emg: np.ndarray
    activations: np.ndarray
    torque_nm: np.ndarray
    channels: tuple[str, ...] = CANONICAL_MUSCLES
    notes: list[str] = field(default_factory=list)
    torque_sd_nm: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.trial)

    def subset(self, mask) -> "CalibrationTrials":
        mask = np.asarray(mask)
        return CalibrationTrials(
            subject=self.subject, recording=[r for r, keep in zip(self.recording, mask) if keep] if mask.dtype == bool
            else [self.recording[i] for i in mask], trial=self.trial[mask], condition_angle_deg=self.condition_angle_deg[mask],
            angle_deg=self.angle_deg[mask], emg=self.emg[mask], activations=self.activations[mask],
            torque_nm=self.torque_nm[mask], channels=self.channels, notes=list(self.notes),
            torque_sd_nm=None if self.torque_sd_nm is None else self.torque_sd_nm[mask])

    @property
    def peak_nm(self) -> float:
        return float(np.max(np.abs(self.torque_nm))) if len(self) else float("nan")

    def distinct_angles(self) -> list[float]:
        """The distinct knee angles of the trials (conditions more than 5 deg apart)."""
        angles = sorted(set(np.round(self.condition_angle_deg, 6)))
        kept = []
        for angle in angles:
            if not kept or angle - kept[-1] > DISTINCT_ANGLE_DEG:
                kept.append(float(angle))
        return kept


def calibration_trials(activations: pd.DataFrame, trials: pd.DataFrame, *, subject: str,
                       channels=CANONICAL_MUSCLES) -> CalibrationTrials:
    """A subject's :class:`CalibrationTrials` from the study's long activation table (``recording``,
    ``subject``, ``knee_angle_deg``, ``trial``, ``muscle``, ``feature``, ``reference``,
    ``activation``) and trials table (``recording``, ``trial``, ``measured_torque_nm``,
    ``measured_angle_deg``, ``torque_flags``, ``measured_torque_unit``).

    Trials flagged saturated or flat are left out (and said so in ``notes``); a recording whose
    torque is unscaled or flexion-positive, or a subject without measured torque, is an
    :class:`InputError` naming the recording (or the subject).
    """
    part = activations[activations["subject"].astype(str) == str(subject)]
    if part.empty:
        raise InputError(str(subject), "no activations of this subject")
    if "measured_torque_nm" not in trials.columns and "measured_torque_value" not in trials.columns:
        raise InputError(str(subject), "the study has no measured torque (no Torque column or torque channel in its "
                                       "recordings); calibrate with normative=True (--normative) instead")
    notes = []
    info = trials[trials["subject"].astype(str) == str(subject)].set_index(["recording", "trial"])
    for recording, rows in info.groupby(level=0):
        flags = {f for text in rows.get("torque_flags", pd.Series(dtype=str)).fillna("") for f in str(text).split(",") if f}
        refused = [f for f in REFUSING_FLAGS if f in flags]
        if refused:
            why = {"unscaled": "its torque channel is not in N·m (no unit in the file); give torque_nm_per_unit= "
                               "(--torque-scale) to calibrate it",
                   "flexion-positive": "its torque channel is flexion-positive (the contractions push it negative); "
                                       "flip its sign with a negative torque_nm_per_unit= (--torque-scale)"}[refused[0]]
            raise InputError(recording, f"cannot calibrate subject {subject} on this recording: {why}")
    keys, rows = [], []
    for (recording, trial), group in part.groupby(["recording", "trial"], sort=True):
        keys.append((recording, int(trial)))
        rows.append(group)
    channels = tuple(channels)
    emg = np.zeros((len(keys), len(channels)))
    acts = np.zeros_like(emg)
    condition = np.empty(len(keys))
    angle = np.empty(len(keys))
    torque = np.full(len(keys), np.nan)
    keep = np.ones(len(keys), dtype=bool)
    recorded = set()
    for i, ((recording, trial), group) in enumerate(zip(keys, rows)):
        condition[i] = float(group["knee_angle_deg"].iloc[0])
        for muscle, feature, reference, activation in zip(group["muscle"], group["feature"], group["reference"],
                                                          group["activation"]):
            if muscle not in channels:
                continue
            j = channels.index(muscle)
            recorded.add(muscle)
            value = float(feature) / float(reference) if np.isfinite(feature) and np.isfinite(reference) and reference > 0 \
                else float("nan")
            if not np.isfinite(value) or not np.isfinite(activation):
                keep[i] = False
                notes.append(f"{recording} trial {trial}: channel {muscle} unusable (flat EMG); trial left out")
                break
            emg[i, j] = max(value, 0.0)
            acts[i, j] = float(activation)
        key = (recording, trial)
        if key not in info.index:
            keep[i] = False
            notes.append(f"{recording} trial {trial}: no measured torque; trial left out")
            angle[i] = condition[i]
            continue
        row = info.loc[key]
        measured_angle = float(row.get("measured_angle_deg", float("nan")))
        angle[i] = measured_angle if math.isfinite(measured_angle) else condition[i]
        flags = [f for f in str(row.get("torque_flags", "") or "").split(",") if f]
        bad = [f for f in flags if f in EXCLUDING_FLAGS]
        if bad:
            keep[i] = False
            notes.append(f"{recording} trial {trial}: torque {bad[0]}; trial left out")
            continue
        value = float(row.get("measured_torque_nm", float("nan")))
        if not math.isfinite(value):
            keep[i] = False
            notes.append(f"{recording} trial {trial}: no measured torque in N·m; trial left out")
            continue
        torque[i] = value
    data = CalibrationTrials(
        subject=str(subject), recording=[k[0] for k in keys], trial=np.array([k[1] for k in keys], dtype=int),
        condition_angle_deg=condition, angle_deg=angle, emg=emg, activations=acts, torque_nm=torque,
        channels=tuple(m for m in channels if m in recorded), notes=notes)
    return data.subset(keep)


# ------------------------------------------------------------------------------------- the fit


@dataclass
class Calibration:
    """A subject's fitted leg.

    ``parameters`` one row per fitted parameter (``name``, ``kind``, ``targets``, ``value``,
    ``generic``, ``low``, ``high``, ``at_bound`` ("low", "high" or ""), ``bound_hit``, ``sd``
    (standard deviation from the fit's curvature), ``ci95_low``, ``ci95_high`` (its 95 % interval),
    ``identified`` (see the module's text), ``confounded_with`` (the parameters it trades off
    with, comma-separated), ``relative_to`` (what a strength is relative to), ``source``);
    ``parameter_set`` the set fitted and ``parameter_set_reason`` why (the trials, the groups
    kept generic); ``confounded`` the sets that trade off (``parameters``, ``r`` their correlation,
    or a strength's multiple correlation with its gains, ``combination`` {exponents, value, ci95},
    ``text``); ``covariance`` the parameters' covariance;
    ``muscle_scales`` model muscle -> {max_isometric_force, optimal_fiber_length,
    tendon_slack_length} factors; ``gains`` (7,) EMG gains; ``shape_factor`` A; ``fit`` R², RMSE
    (N·m and % of peak), bias, on OpenSim's torques when checked (``opensim_checked``);
    ``predictions`` per trial measured / predicted (OpenSim) / fast / generic torque; ``model``
    the calibrated KneeModel (when built); ``notes`` bound hits and left-out trials in words.
    """

    subject: str
    parameters: list[dict]
    muscle_scales: dict[str, dict]
    gains: np.ndarray
    shape_factor: float
    fit: dict
    predictions: pd.DataFrame
    optimiser: dict
    notes: list[str] = field(default_factory=list)
    model: object = None
    osim_path: Path | None = None
    x: np.ndarray | None = None
    parameter_set: str = ""
    parameter_set_reason: str = ""
    confounded: list[dict] = field(default_factory=list)
    covariance: np.ndarray | None = None

    def activations(self, emg) -> np.ndarray:
        """Calibrated activations (..., 7) of normalised EMG (..., 7)."""
        return activation_from_emg(emg, self.gains, self.shape_factor)

    def parameter_values(self) -> dict[str, float]:
        return {row["name"]: row["value"] for row in self.parameters}

    def parameter_summary(self) -> dict[str, dict]:
        """Name -> ``{"value", "ci95": [lo, hi], "identified", "bound_hit"}`` (and ``confounded_with``,
        ``relative_to`` when they say something): what ``calibrate --json`` gives per parameter."""
        return {row["name"]: parameter_entry(row) for row in self.parameters}

    @property
    def bounds_hit(self) -> list[str]:
        return [f"{row['name']} at its {row['at_bound']} bound ({row['value']:.4g})" for row in self.parameters
                if row["at_bound"]]


def parameter_entry(row: dict) -> dict:
    """One parameter row as ``calibrate --json`` gives it: ``{"value", "ci95": [lo, hi],
    "identified", "bound_hit"}``, with ``confounded_with`` (a list) and ``relative_to`` when set
    (None for an interval that could not be had)."""
    entry = {"value": float(row["value"]), "ci95": [_finite_or_none(row["ci95_low"]), _finite_or_none(row["ci95_high"])],
             "identified": bool(row["identified"]), "bound_hit": bool(row["bound_hit"])}
    if row.get("confounded_with"):
        entry["confounded_with"] = str(row["confounded_with"]).split(",")
    if row.get("relative_to"):
        entry["relative_to"] = row["relative_to"]
    return entry


def fit_metrics(measured, predicted, *, peak_nm: float | None = None) -> dict:
    """R² (1 - SSres/SStot about the measured mean), RMSE (N·m and % of the peak measured torque),
    bias (mean predicted - measured, N·m) and n."""
    measured = np.asarray(measured, dtype=float)
    predicted = np.asarray(predicted, dtype=float)
    n = int(len(measured))
    if n == 0:
        return {"r2": float("nan"), "rmse_nm": float("nan"), "rmse_pct": float("nan"), "bias_nm": float("nan"), "n": 0}
    error = predicted - measured
    ss_res = float(np.sum(error ** 2))
    ss_tot = float(np.sum((measured - measured.mean()) ** 2))
    peak = float(np.max(np.abs(measured))) if peak_nm is None else float(peak_nm)
    rmse = math.sqrt(ss_res / n)
    return {"r2": 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan"), "rmse_nm": rmse,
            "rmse_pct": 100.0 * rmse / peak if peak > 0 else float("nan"), "bias_nm": float(error.mean()), "n": n}


class _Problem:
    """The residuals of one subject's fit over a parameter vector."""

    def __init__(self, evaluator: LegEvaluator, data: CalibrationTrials, params: list[Parameter], *,
                 fixed_gains=None, fixed_shape=0.0):
        self.evaluator = evaluator
        self.data = data
        self.params = params
        self.rows = evaluator.index(data.angle_deg)
        self.unit = max(TORQUE_UNIT_FRACTION * data.peak_nm, 1e-3) if data.torque_sd_nm is None \
            else np.asarray(data.torque_sd_nm, dtype=float)
        self.columns = {m: i for i, m in enumerate(evaluator.muscles)}
        self.channels = model_channels(evaluator.model)
        self.fixed_gains = np.ones(len(self.channels)) if fixed_gains is None else np.asarray(fixed_gains, float)
        self.fixed_shape = float(fixed_shape)
        self.low = np.array([p.low for p in params])
        self.high = np.array([p.high for p in params])
        self.generic = np.array([p.generic for p in params])
        self.width = np.array([PRIOR_WIDTH[p.kind] * (p.high - p.low) for p in params])
        # rest torque is the same for every trial at one angle: solve it once per distinct angle
        self.unique_rows, self.inverse = np.unique(self.rows, return_inverse=True)

    def unpack(self, x):
        n = len(self.evaluator.muscles)
        scales = {"strength": np.ones(n), "optimal_fiber_length": np.ones(n), "tendon_slack_length": np.ones(n)}
        gains = self.fixed_gains.copy()
        shape = self.fixed_shape
        for value, p in zip(x, self.params):
            if p.kind in scales:
                for muscle in p.targets:
                    scales[p.kind][self.columns[muscle]] = value
            elif p.kind == "emg_gain":
                gains[self.channels.index(p.targets[0])] = value
            else:
                shape = value
        return scales, gains, shape

    def predict(self, x, emg=None, rows=None):
        scales, gains, shape = self.unpack(x)
        params = self.evaluator.parameters(scales["strength"], scales["optimal_fiber_length"],
                                           scales["tendon_slack_length"])
        emg = self.data.emg if emg is None else emg
        rows = self.rows if rows is None else rows
        acts = activation_from_emg(emg, gains, shape)
        if rows is self.rows:
            rest = self.evaluator.torque(self.unique_rows, np.zeros((len(self.unique_rows), acts.shape[1])), params)
            rest = rest[self.inverse]
        else:
            rest = self.evaluator.torque(rows, np.zeros_like(acts), params)
        return self.evaluator.torque(rows, acts, params) - rest

    def residuals(self, x):
        torque = (self.predict(x) - self.data.torque_nm) / self.unit
        prior = (np.asarray(x) - self.generic) / self.width
        return np.concatenate([torque, prior])


@dataclass
class ParameterChoice:
    """The parameters a calibration fits: the set's ``name`` (a key of :data:`PARAMETER_SETS`), the
    :class:`~synergysim.calibration.parameters.Parameter` list, the ``groups`` calibrated, the
    groups kept generic and why (``kept``), and the ``reason`` in words."""

    name: str
    params: list[Parameter]
    groups: tuple[str, ...]
    kept: dict[str, str]
    reason: str


def group_loads(evaluator: LegEvaluator, data: CalibrationTrials, model) -> dict[str, float]:
    """Group -> the largest magnitude (N·m) over the trials of its active torque in the generic
    model, its channels' activations alone (the others at rest)."""
    from synergysim.calibration.parameters import group_channels, muscle_groups

    rows = evaluator.index(data.angle_deg)
    generic = evaluator.parameters()
    by_channel = group_channels(model)
    loads = {}
    for group in muscle_groups(model):
        mask = np.array([c in by_channel[group] for c in model_channels(model)], dtype=float)
        torque = evaluator.active_torque(rows, data.activations * mask, generic)
        loads[group] = float(np.max(np.abs(torque))) if len(torque) else 0.0
    return loads


def choose_parameters(model, data: CalibrationTrials, *, parameters: str = "auto", strength: str = "groups",
                      lengths: str = "groups", fit_lengths: bool = True, fit_emg: bool = True, gains: str = "relative",
                      groups=None, evaluator: LegEvaluator | None = None, richest: str | None = None) -> ParameterChoice:
    """The parameter set of one subject's calibration (see the module's text): ``parameters``
    "auto" or a key of :data:`PARAMETER_SETS`; ``richest`` caps "auto" (the cross-validation folds
    fit no richer a set than the whole subject's). InputError naming the subject, the options and
    the ``[calibration]`` keys when the trials cannot support what is asked."""
    from synergysim.calibration.parameters import group_channels, muscle_groups

    check_option("parameters", parameters, PARAMETER_CHOICES)
    if data.emg.shape[1] != len(model_channels(model)):
        raise InputError(data.subject, f"the trials have {data.emg.shape[1]} EMG columns, the model's task "
                                       f"{len(model_channels(model))} channels ({', '.join(model_channels(model))}): "
                                       "build the trials with calibration_trials(..., channels=model.channels)")
    usable = len(data)
    if usable < MIN_TRIALS:
        raise InputError(data.subject, f"{usable} usable trial(s) with a measured torque; the calibration needs at least "
                                       f"{MIN_TRIALS}" + (f" ({'; '.join(data.notes[:3])})" if data.notes else ""))
    angles = data.distinct_angles()
    angle_text = f"{len(angles)} knee angle(s) ({', '.join(f'{a:g}' for a in angles)} deg)"
    available = muscle_groups(model)
    kept: dict[str, str] = {}
    if groups is not None:
        for name in groups:
            check_option("groups", name, tuple(group_channels(model)))
        chosen = tuple(g for g in available if g in groups)
        if not chosen:
            raise InputError("[calibration] groups", f"none of {', '.join(groups)} is among the model's groups "
                                                     f"({', '.join(available) or 'none'})")
    else:
        evaluator = evaluator or LegEvaluator(model, data.angle_deg)
        loads = group_loads(evaluator, data, model)
        floor = GROUP_LOAD_FRACTION * data.peak_nm
        chosen = tuple(g for g in available if loads.get(g, 0.0) >= floor)
        if not chosen and loads:
            chosen = (max(loads, key=loads.get),)
        for group in available:
            if group not in chosen:
                kept[group] = (f"its torque in these trials is at most {loads[group]:.1f} N·m, under "
                               f"{GROUP_LOAD_FRACTION:.0%} of the {data.peak_nm:.0f} N·m peak")

    def build(name):
        with_lengths, with_gains, with_shape = PARAMETER_SETS[name]
        return parameter_set(model, strength=strength, lengths=lengths, fit_lengths=with_lengths, fit_emg=with_gains,
                             fit_shape=with_shape, gains=gains, channels=data.channels, groups=chosen)

    kept_text = "".join(f"; {g} kept generic ({why}: calibrate it with trials that load it, or name it in "
                        f"[calibration] groups)" for g, why in kept.items())
    if parameters != "auto":
        with_lengths, with_gains, _ = PARAMETER_SETS[parameters]
        if (with_lengths and not fit_lengths) or (with_gains and not fit_emg):
            what, key = ("lengths", "fit_lengths") if with_lengths and not fit_lengths else ("EMG gains", "fit_emg")
            raise InputError("[calibration] parameters", f"{parameters!r} fits {what}, which {key} = false leaves out")
        if with_lengths and len(angles) < MIN_ANGLES_FOR_LENGTHS:
            raise InputError(data.subject, f"trials at {angle_text}; fitting the fibre and tendon slack lengths "
                                           f"([calibration] parameters = {parameters!r}) needs at least "
                                           f"{MIN_ANGLES_FOR_LENGTHS} angles: record more angles, or set [calibration] "
                                           "parameters = \"auto\" (the default), \"strength+gains\" or \"strength\"")
        params = build(parameters)
        if usable < len(params):
            raise InputError(data.subject, f"{usable} usable trials for {len(params)} parameters ([calibration] "
                                           f"parameters = {parameters!r}); record more trials, or set [calibration] "
                                           "parameters = \"auto\" (the default: the set the trials support) or a "
                                           "smaller set (\"strength+lengths\", \"strength\")")
        return ParameterChoice(parameters, params, chosen, kept,
                               f"{parameters} (asked for: [calibration] parameters): {len(params)} parameters on "
                               f"{usable} trials at {len(angles)} angle(s){kept_text}")
    names = list(PARAMETER_SETS)
    if richest is not None:
        names = names[names.index(richest):]
    refused = []
    for name in names:
        with_lengths, with_gains, _ = PARAMETER_SETS[name]
        if (with_lengths and not fit_lengths) or (with_gains and not fit_emg):
            continue
        if with_lengths and len(angles) < MIN_ANGLES_FOR_LENGTHS:
            text = f"the lengths need trials at {MIN_ANGLES_FOR_LENGTHS} angles or more"
            if text not in refused:
                refused.append(text)
            continue
        params = build(name)
        if usable >= TRIALS_PER_PARAMETER * len(params) or name == "strength":
            if usable < len(params):
                raise InputError(data.subject, f"{usable} usable trials for {len(params)} strength scales; record more "
                                               "trials, or name fewer groups ([calibration] groups)")
            why = "; ".join(refused)
            return ParameterChoice(name, params, chosen, kept,
                                   f"{name}: {len(params)} parameters, chosen automatically ([calibration] parameters "
                                   f"= \"auto\") for {usable} usable trials at {len(angles)} angle(s), at least "
                                   f"{TRIALS_PER_PARAMETER} per parameter" + (f"; not richer: {why}" if why else "")
                                   + kept_text)
        refused.append(f"{name} ({len(params)} parameters) needs {TRIALS_PER_PARAMETER * len(params)} trials")
    raise AssertionError("the ladder ends with 'strength', which is always chosen")


def calibrate(model, data: CalibrationTrials, *, parameters: str = "auto", strength: str = "groups",
              lengths: str = "groups", fit_lengths: bool = True, fit_emg: bool = True, gains: str = "relative",
              groups=None, opensim_check: bool = True, osim_path=None, evaluator: LegEvaluator | None = None,
              start=None, max_nfev: int = 400, richest: str | None = None) -> Calibration:
    """Fit one subject's leg to its measured torques (see the module's text).

    Parameters
    ----------
    model : KneeModel
        The generic model (Thelen2003 knee muscles).
    data : CalibrationTrials
        The subject's trials (:func:`calibration_trials`).
    parameters : str, default="auto"
        "auto" (the set the trials support, :func:`choose_parameters`) or a key of
        :data:`PARAMETER_SETS` (``[calibration] parameters``).
    strength, lengths : {"groups", "muscles"}, default="groups"
        One strength / length scale per muscle group or per muscle.
    fit_lengths, fit_emg : bool, default=True
        Allow the optimal fibre and tendon slack lengths; the EMG gains and shape factor.
    gains : {"relative", "absolute"}, default="relative"
        EMG gains relative to each group's reference channel, or one per channel
        (:mod:`synergysim.calibration.parameters`).
    groups : sequence of str, optional
        Calibrate these muscle groups (default: those the trials load).
    opensim_check : bool, default=True
        Build the calibrated leg in OpenSim and report the fit on OpenSim's torques.
    osim_path : path, optional
        Where to write the calibrated ``.osim`` (default: a temporary file, removed).
    evaluator : LegEvaluator, optional
        Reused across calls (cross-validation); must cover the trials' angles.
    start : dict, optional
        Parameter name -> starting value (default: the generic model).
    max_nfev : int, default=400
        Most residual evaluations of the optimiser (per fit; there are two).
    richest : str, optional
        With ``parameters="auto"``, the richest set allowed.

    Returns
    -------
    Calibration
    """
    from scipy.optimize import least_squares

    started = time.perf_counter()
    evaluator = evaluator or LegEvaluator(model, data.angle_deg)
    choice = choose_parameters(model, data, parameters=parameters, strength=strength, lengths=lengths,
                               fit_lengths=fit_lengths, fit_emg=fit_emg, gains=gains, groups=groups,
                               evaluator=evaluator, richest=richest)
    params = choice.params
    problem = _Problem(evaluator, data, params)
    x0 = problem.generic.copy()
    if start:
        for i, p in enumerate(params):
            if p.name in start:
                x0[i] = float(np.clip(start[p.name], p.low, p.high))
    else:  # the strength scales from the ratio of measured to generic torque (a better start than 1)
        ratio = _strength_start(problem, x0)
        for i, p in enumerate(params):
            if p.kind == "strength":
                x0[i] = ratio

    def solve(start_x):
        return least_squares(problem.residuals, start_x, bounds=(problem.low, problem.high), method="trf",
                             x_scale=problem.high - problem.low, diff_step=1e-4, max_nfev=max_nfev)

    result = solve(x0)
    nfev = int(result.nfev)
    n, k = len(data), len(params)
    noise_sd = float("nan")
    if data.torque_sd_nm is not None:  # known uncertainties: no scatter to estimate
        noise_sd = np.asarray(data.torque_sd_nm, dtype=float)
    elif n > k:  # weight the torques by their own scatter and fit again (see the module's text)
        residual = problem.predict(result.x) - data.torque_nm
        noise_sd = math.sqrt(float(np.sum(residual ** 2)) / (n - k))
        floor = 1e-3 * TORQUE_UNIT_FRACTION * data.peak_nm
        if noise_sd > floor and abs(math.log(noise_sd / problem.unit)) > math.log(1.05):
            problem.unit = noise_sd
            result = solve(result.x)
            nfev += int(result.nfev)
            residual = problem.predict(result.x) - data.torque_nm
            noise_sd = math.sqrt(float(np.sum(residual ** 2)) / (n - k))
    # a value a rounding error off its bound is on it (A = -1e-17 is the linear limit A = 0)
    x = np.where(np.abs(result.x - problem.low) <= 1e-9 * (problem.high - problem.low), problem.low, result.x)
    x = np.where(np.abs(x - problem.high) <= 1e-9 * (problem.high - problem.low), problem.high, x)
    scales, gains_fitted, shape = problem.unpack(x)
    known = data.torque_sd_nm is not None
    intervals = parameter_intervals(problem, x, noise_sd=noise_sd, dof=None if known else n - k)
    rows = []
    notes = list(data.notes)
    for i, (value, p) in enumerate(zip(x, params)):
        tolerance = AT_BOUND_FRACTION * (p.high - p.low)
        at = "low" if value <= p.low + tolerance else "high" if value >= p.high - tolerance else ""
        partners = [intervals["names"][j] for j in intervals["confounded_with"][i]]
        half = intervals["half_width"][i]
        scale = (p.high - p.low) if p.kind == "shape_factor" else abs(float(value))
        narrow = bool(np.isfinite(half) and half <= IDENTIFIED_HALF_WIDTH * scale)
        rows.append({"name": p.name, "kind": p.kind, "targets": ",".join(p.targets), "value": float(value),
                     "generic": p.generic, "low": p.low, "high": p.high, "at_bound": at, "bound_hit": bool(at),
                     "sd": float(intervals["sd"][i]), "ci95_low": float(intervals["ci95"][i][0]),
                     "ci95_high": float(intervals["ci95"][i][1]),
                     "identified": bool(narrow and not at and not partners), "confounded_with": ",".join(partners),
                     "relative_to": STRENGTH_RELATIVE_TO if p.kind == "strength" else "", "source": p.source})
        if at:
            meaning = " (the linear EMG-to-activation limit)" if p.kind == "shape_factor" and at == "high" else ""
            notes.append(f"{p.name} ended on its {at} bound {p.low if at == 'low' else p.high:g}{meaning}")
    for pair in intervals["pairs"]:
        notes.append(pair["text"])
    if not np.all(np.isfinite(noise_sd)):
        notes.append(f"{n} trial(s) for {k} parameter(s): no residual degrees of freedom, no interval; nothing is "
                     "called identified")
    muscle_scales = {}
    for muscle, column in problem.columns.items():
        factors = {"max_isometric_force": float(scales["strength"][column]),
                   "optimal_fiber_length": float(scales["optimal_fiber_length"][column]),
                   "tendon_slack_length": float(scales["tendon_slack_length"][column])}
        if any(abs(v - 1.0) > 0 for v in factors.values()):
            muscle_scales[muscle] = factors
    fast = problem.predict(x)
    generic = generic_prediction(evaluator, data)
    predictions = pd.DataFrame({
        "recording": data.recording, "subject": data.subject, "trial": data.trial,
        "knee_angle_deg": data.condition_angle_deg, "angle_deg": data.angle_deg, "measured_nm": data.torque_nm,
        "predicted_nm": fast, "fast_nm": fast, "generic_nm": generic, "fold": "fit"})
    calibration = Calibration(
        subject=data.subject, parameters=rows, muscle_scales=muscle_scales, gains=gains_fitted,
        shape_factor=float(shape), fit={}, predictions=predictions, notes=notes, x=x,
        parameter_set=choice.name, parameter_set_reason=choice.reason, confounded=intervals["pairs"],
        covariance=intervals["covariance"],
        optimiser={"method": "scipy.optimize.least_squares (trf)", "status": int(result.status),
                   "message": str(result.message), "nfev": nfev, "cost": float(result.cost),
                   "noise_sd_nm": float(np.mean(noise_sd)), "seconds": 0.0})
    calibration.fit = {**fit_metrics(data.torque_nm, fast, peak_nm=data.peak_nm), "peak_nm": data.peak_nm,
                       "opensim_checked": False, "evaluator_max_difference_nm": float("nan")}
    if opensim_check:
        opensim_torques(model, calibration, data, osim_path=osim_path)
    calibration.optimiser["seconds"] = time.perf_counter() - started
    return calibration


def parameter_intervals(problem: "_Problem", x, *, noise_sd, dof: int | None) -> dict:
    """The fit's covariance, each parameter's standard deviation and 95 % interval, and the
    confounded pairs (see the module's text). ``noise_sd`` the trials' torque scatter (N·m; NaN
    without residual degrees of freedom: no interval), or each trial's known uncertainty (an
    array, ``dof`` None: the normal quantile)."""
    from scipy.stats import norm
    from scipy.stats import t as student

    x = np.asarray(x, dtype=float)
    k = len(x)
    names = [p.name for p in problem.params]
    out = {"names": names, "sd": np.full(k, np.nan), "half_width": np.full(k, np.nan),
           "ci95": [(float("nan"), float("nan"))] * k, "confounded_with": [[] for _ in range(k)], "pairs": [],
           "covariance": None}
    noise = np.broadcast_to(np.asarray(noise_sd, dtype=float), (len(problem.data),))
    if not (np.all(np.isfinite(noise)) and np.all(noise > 0) and (dof is None or dof > 0)):
        return out
    jacobian = np.empty((len(problem.data), k))
    for j in range(k):
        step = 1e-4 * (problem.high[j] - problem.low[j])
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        jacobian[:, j] = (problem.predict(up) - problem.predict(down)) / (2 * step)
    weighted = jacobian / noise[:, None]
    information = weighted.T @ weighted + np.diag(1.0 / problem.width ** 2)
    covariance = np.linalg.inv(information)  # positive definite: the regularising term is on the diagonal
    sd = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    quantile = float(student.ppf(0.5 + CI_LEVEL / 2, dof)) if dof is not None else float(norm.ppf(0.5 + CI_LEVEL / 2))
    half = quantile * sd
    out.update(sd=sd, half_width=half, covariance=covariance,
               ci95=[(float(max(v - h, p.low)), float(min(v + h, p.high))) for v, h, p in zip(x, half, problem.params)])
    correlation = covariance / np.outer(sd, sd)
    sets = []
    for i in range(k):  # pairs that trade off
        for j in range(i + 1, k):
            if abs(correlation[i, j]) > CONFOUNDED_R:
                sets.append(([i, j], float(correlation[i, j])))
    for i, p in enumerate(problem.params):  # a strength and its group's EMG gains, together
        if p.kind != "strength":
            continue
        channels = {c for muscle in p.targets for c in problem.evaluator.model.muscle_map.rules.get(muscle, ())}
        gains = [j for j, q in enumerate(problem.params) if q.kind == "emg_gain" and q.targets[0] in channels]
        if len(gains) < 2:
            continue  # one gain: a pair, above
        c = covariance[np.ix_(gains, [i])][:, 0]
        multiple = math.sqrt(max(0.0, float(c @ np.linalg.solve(covariance[np.ix_(gains, gains)], c)) / covariance[i, i]))
        if multiple > CONFOUNDED_R:
            sets.append(([i, *gains], multiple))
    for members, r in sets:
        for a in members:
            out["confounded_with"][a].extend(b for b in members if b != a and b not in out["confounded_with"][a])
        out["pairs"].append(_confounded_set(names, x, covariance, members, r, quantile))
    return out


def _confounded_set(names, x, covariance, indices, r, quantile) -> dict:
    """Parameters that trade off (a pair, correlation ``r``; or a strength and its group's gains,
    multiple correlation ``r``) and the combination of them the torques fix: the least uncertain
    direction of their covariance in log terms (``x_0 · x_1^c1 · ...``) when all are positive, its
    value and 95 % interval."""
    members = [names[i] for i in indices]
    entry = {"parameters": members, "r": float(r), "combination": None}
    what = f"correlation {r:+.2f}" if len(members) == 2 else f"multiple correlation {r:.2f}"
    text = (f"{members[0]} and {', '.join(members[1:])} trade off ({what}): the torques fix a combination of "
            "them, not each")
    values = x[indices]
    if np.all(values > 0):
        sub = covariance[np.ix_(indices, indices)] / np.outer(values, values)  # covariance of the logs
        _, vectors = np.linalg.eigh(sub)
        direction = vectors[:, 0] / vectors[0, 0]
        value = float(np.exp(direction @ np.log(values)))
        spread = quantile * math.sqrt(max(float(direction @ sub @ direction), 0.0))
        low, high = value * math.exp(-spread), value * math.exp(spread)
        entry["combination"] = {"exponents": [float(e) for e in direction], "value": value, "ci95": [low, high]}
        product = " x ".join([members[0]] + [f"{m}^{e:.2f}" for m, e in zip(members[1:], direction[1:])])
        text += f": {product} = {value:.3g} (95 % {low:.3g}-{high:.3g})"
    entry["text"] = text
    return entry


def _finite_or_none(value):
    return float(value) if value is not None and math.isfinite(float(value)) else None


def _strength_start(problem: _Problem, x0) -> float:
    """The strength factor that best scales the generic torques to the measured ones (least squares),
    within the strength bounds."""
    predicted = problem.predict(x0)
    denominator = float(np.dot(predicted, predicted))
    ratio = float(np.dot(predicted, problem.data.torque_nm)) / denominator if denominator > 0 else 1.0
    strength = [p for p in problem.params if p.kind == "strength"]
    return float(np.clip(ratio, strength[0].low, strength[0].high)) if strength else 1.0


def generic_prediction(evaluator: LegEvaluator, data: CalibrationTrials) -> np.ndarray:
    """The generic model's torque (plateau - rest) of each trial from the study's activations."""
    rows = evaluator.index(data.angle_deg)
    return evaluator.active_torque(rows, data.activations, evaluator.parameters())


def opensim_torques(model, calibration: Calibration, data: CalibrationTrials, *, osim_path=None) -> np.ndarray:
    """Build the calibrated leg in OpenSim, recompute each trial's torque there (static
    equilibrium, trial activations minus rest) and make it the calibration's prediction and fit.
    Returns OpenSim's torques (N·m)."""
    from synergysim.model.calibrated import scaled_knee_model

    with tempfile.TemporaryDirectory(prefix="synergysim-calibration-") as folder:
        path = Path(osim_path) if osim_path is not None else Path(folder) / f"{_safe(data.subject)}.osim"
        calibrated = scaled_knee_model(model, calibration.muscle_scales, path)
        torques = active_torques(calibrated, data.angle_deg, calibration.activations(data.emg))
    fast = calibration.predictions["fast_nm"].to_numpy()
    calibration.predictions["predicted_nm"] = torques
    calibration.fit = {**fit_metrics(data.torque_nm, torques, peak_nm=data.peak_nm), "peak_nm": data.peak_nm,
                       "opensim_checked": True, "evaluator_max_difference_nm": float(np.max(np.abs(torques - fast)))}
    if osim_path is not None:
        calibration.model = calibrated
        calibration.osim_path = path
    return torques


def active_torques(model, angles_deg, activations) -> np.ndarray:
    """OpenSim's static torque at each trial's activations (n, 7) minus the torque at rest at the
    same angle (:func:`synergysim.protocol.isometric_knee_torque`), N·m."""
    from synergysim.protocol import isometric_knee_torque

    rest = {}
    torques = np.empty(len(angles_deg))
    for i, angle in enumerate(np.asarray(angles_deg, dtype=float)):
        key = round(float(angle), 9)
        if key not in rest:
            rest[key] = isometric_knee_torque(model, angle, {}, include_gravity=False).knee_torque_nm
        active = isometric_knee_torque(model, angle, dict(zip(model_channels(model), np.asarray(activations[i]).tolist())),
                                       include_gravity=False).knee_torque_nm
        torques[i] = active - rest[key]
    return torques


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in str(text)) or "subject"


__all__ = ["CI_LEVEL", "CONFOUNDED_R", "Calibration", "CalibrationTrials", "EXCLUDING_FLAGS", "GROUP_LOAD_FRACTION",
           "IDENTIFIED_HALF_WIDTH", "MIN_ANGLES_FOR_LENGTHS", "MIN_TRIALS", "PARAMETER_CHOICES", "PARAMETER_SETS",
           "ParameterChoice", "REFUSING_FLAGS", "TORQUE_UNIT_FRACTION", "TRIALS_PER_PARAMETER", "active_torques",
           "calibrate", "calibration_trials", "choose_parameters", "fit_metrics",
           "generic_prediction", "group_loads", "opensim_torques", "parameter_entry", "parameter_intervals"]
