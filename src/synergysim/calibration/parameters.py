"""What a subject's calibration fits, and within which published bounds.

Per subject (Lloyd & Besier 2003; Pizzolato et al. 2015, CEINMS):

- a **strength scale** (factor on the maximal isometric force) per muscle group -
  quadriceps (driven by RF VL VM), hamstrings (ST BF), triceps surae (MG) - or per muscle;
- **optimal fibre length** and **tendon slack length** scales of the knee muscles, per group or per
  muscle (they move the torque-angle curve);
- the **EMG-to-activation mapping**: a gain per EMG channel on the study's normalised EMG (its
  activation before clipping), and the non-linear shape factor A of Lloyd & Besier (2003):
  ``a = (exp(A u) - 1) / (exp(A) - 1)`` with ``u = min(gain * e, 1)`` (A -> 0 is linear).

On another task than the knee extension (issue 17: the elbow, the ankle, a knee flexion task) the
groups are by function (:func:`group_channels`): ``agonists``, the task's channels that act in its
direction (e.g. MG and LG for the ankle's plantarflexion), and ``antagonists``, those acting
against it (TA); the reference channel of the agonists is the task's (the paper's reference
muscle, e.g. MG).

A model muscle belongs to a group when every channel that drives it (its muscle-map rule) is one
of the group's channels and it crosses the knee (the task's joint); muscles no channel drives, or that do not cross
the knee (TA), keep their parameters. On the built-in knee (gait2392's whole knee) the heads no
electrode reaches join their synergists' group through the default rule: quadriceps = rect_fem,
vas_lat, vas_med and vas_int (mean(VL, VM)); hamstrings = semiten, semimem (ST), bifemlh and
bifemsh (BF); triceps surae = med_gas and lat_gas (MG; soleus does not cross the knee and is not
in the model). Sartorius, gracilis and tensor fasciae latae, which no channel drives, keep
gait2392's parameters.

Bounds (:data:`BOUNDS`), each from the literature:

- strength 0.5-2.5: the strength coefficients of Lloyd & Besier (2003) and of CEINMS's calibration
  (its manual's example ``strengthCoefficient`` range 0.5-2.5 per muscle group; Pizzolato et al.
  2015); Gardinier et al. (2012, Table 1) use 50-250 %;
- optimal fibre length x0.8-1.2: +-20 % of the published values (Gardinier et al. 2012, Table 1);
- tendon slack length x0.85-1.15: CEINMS's calibration (``tendonSlackLength`` relative to the
  subject's value, 0.85-1.15; Pizzolato et al. 2015);
- shape factor A from -3 to 0: Lloyd & Besier (2003), "-3 < A < 0", 0 the linear limit
  (CEINMS: -2.999 to -0.001);
- EMG gain x0.5-2: synergysim's own choice, stated as such: a factor of two either way around the
  study's normalisation, the spread of maximal surface-EMG amplitudes between muscles under one
  electrode type (about 0.5-1 mV RMS, De Luca 1997) that a normalisation to one reference muscle
  (the paper's, to RF) leaves in.

The fit keeps each parameter near its generic value unless the torques say otherwise: a
regularising term (:data:`PRIOR_WIDTH`, in units of the parameter's bound width) is added to the
torque residuals (Tikhonov regularisation towards the generic model).

EMG gains are **relative** by default (``gains="relative"``): each group's reference channel
(:data:`REFERENCE_CHANNELS`: RF for the quadriceps, ST for the hamstrings, MG for the triceps
surae, or the group's first recorded channel) keeps gain 1 and the other channels of the group get
a gain relative to it. The strength scale and the reference channel's gain multiply each other in
the torque (in the linear range they are exactly confounded), so fitting both says nothing more:
the group's strength absorbs the reference channel's scale and is **relative to the study's EMG
normalisation** (the paper's, to each subject's strongest RF trial), not an absolute strength.
``gains="absolute"`` fits a gain for every channel, the reference too; the fit then reports the
strength and the reference gain as a confounded pair whose product is what the torques identify.

References
----------
De Luca CJ (1997). The use of surface electromyography in biomechanics. J Appl Biomech 13:135-163.
Gardinier ES, Manal K, Buchanan TS, Snyder-Mackler L (2012). Gait and neuromuscular asymmetries
after acute anterior cruciate ligament rupture. Med Sci Sports Exerc 44:1490-1496
(doi:10.1249/MSS.0b013e31824d2783), Table 1.
Lloyd DG, Besier TF (2003). An EMG-driven musculoskeletal model to estimate muscle forces and knee
joint moments in vivo. J Biomech 36:765-776.
Manal K, Buchanan TS (2003). A one-parameter neural activation to muscle activation model:
estimating isometric joint moments from electromyograms. J Biomech 36:1197-1202.
Pizzolato C, Lloyd DG, Sartori M, et al. (2015). CEINMS: a toolbox to investigate the influence of
different neural control solutions on the prediction of muscle excitation and joint moments
during dynamic motor tasks. J Biomech 48:3929-3936.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergysim.errors import InputError, check_option
from synergysim.recording import CANONICAL_MUSCLES

#: The muscle groups whose strength (and lengths) scale together, by the channels that drive them
#: (every model muscle driven only by a group's channels is in it: :func:`muscle_groups`).
MUSCLE_GROUPS: dict[str, tuple[str, ...]] = {
    "quadriceps": ("RF", "VL", "VM"),
    "hamstrings": ("ST", "BF"),
    "triceps_surae": ("MG",),
}

#: (low, high, source) of each kind of parameter.
BOUNDS: dict[str, tuple[float, float, str]] = {
    "strength": (0.5, 2.5, "Lloyd & Besier 2003; CEINMS strength coefficients 0.5-2.5 (Pizzolato et al. 2015)"),
    "optimal_fiber_length": (0.8, 1.2, "+-20 % (Gardinier et al. 2012, Table 1)"),
    "tendon_slack_length": (0.85, 1.15, "CEINMS 0.85-1.15 of the subject's value (Pizzolato et al. 2015)"),
    "emg_gain": (0.5, 2.0, "synergysim's choice: a factor of 2 around the normalisation (De Luca 1997)"),
    "shape_factor": (-3.0, 0.0, "-3 < A < 0, 0 linear (Lloyd & Besier 2003)"),
}

#: Width of the regularising term of each kind, as a fraction of its bound width (see the module's text).
PRIOR_WIDTH: dict[str, float] = {
    "strength": 1.0, "optimal_fiber_length": 0.5, "tendon_slack_length": 0.5, "emg_gain": 0.15,
    "shape_factor": 1.0,
}

#: The generic model's value of each kind (A = 0: linear EMG-to-activation).
GENERIC: dict[str, float] = {"strength": 1.0, "optimal_fiber_length": 1.0, "tendon_slack_length": 1.0,
                             "emg_gain": 1.0, "shape_factor": 0.0}

#: A value within this fraction of its bound width of a bound counts as on the bound.
AT_BOUND_FRACTION = 1e-3

GROUPINGS = ("groups", "muscles")
GAIN_MODES = ("relative", "absolute")
#: The channel of each group whose EMG gain stays 1 with relative gains (the first recorded one of
#: the group's channels when it is not recorded).
REFERENCE_CHANNELS: dict[str, str] = {"quadriceps": "RF", "hamstrings": "ST", "triceps_surae": "MG"}
#: What a strength scale is relative to (the labels of the parameters table and ``--json``).
STRENGTH_RELATIVE_TO = "the study's EMG normalisation (activation = EMG / the subject's reference)"


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: ``name`` (``strength:quadriceps``, ``tendon_slack_length:vas_lat_r``,
    ``emg_gain:VL``, ``shape_factor``), its ``kind`` (a key of :data:`BOUNDS`), the model muscles or
    channels it acts on (``targets``) and its bounds."""

    name: str
    kind: str
    targets: tuple[str, ...]
    low: float
    high: float

    @property
    def generic(self) -> float:
        return GENERIC[self.kind]

    @property
    def source(self) -> str:
        return BOUNDS[self.kind][2]


def activation_from_emg(emg, gains, shape_factor: float) -> np.ndarray:
    """Activations from normalised EMG: ``a = (exp(A u) - 1) / (exp(A) - 1)``, ``u = clip(gain e, 0, 1)``.

    Lloyd & Besier (2003), Eq. 3 (their ``u`` the neural activation, here the isometric plateau).
    ``emg`` (..., n) and ``gains`` (n,) in the model's channel order (the knee's seven,
    CANONICAL_MUSCLES, by default); A in [-3, 0] (0: ``a = u``).
    """
    u = np.clip(np.asarray(emg, dtype=float) * np.asarray(gains, dtype=float), 0.0, 1.0)
    a = float(shape_factor)
    if abs(a) < 1e-6:
        return u + 0.5 * a * u * (u - 1.0)  # first order in A of the expression below
    return np.expm1(a * u) / np.expm1(a)


def is_knee_extension(model) -> bool:
    """Whether the model's task is the knee extension (the knee's named groups, the normative curve)."""
    task = getattr(model, "task", None)
    return task is None or (task.is_knee and task.positive == "extension")


def group_channels(model) -> dict[str, tuple[str, ...]]:
    """Group -> the channels whose muscles form it: on the knee extension :data:`MUSCLE_GROUPS`;
    on another task (issue 17) the groups by function, ``agonists`` (the channels acting in the
    task's direction) and ``antagonists`` (those acting against it), of the model's channels
    (:func:`synergysim.task.agonist_sets`)."""
    if is_knee_extension(model):
        return dict(MUSCLE_GROUPS)
    from synergysim.task import agonist_sets

    agonists, antagonists = agonist_sets(model.task)
    out = {"agonists": tuple(agonists), "antagonists": tuple(antagonists)}
    return {group: channels for group, channels in out.items() if channels}


def model_channels(model) -> tuple[str, ...]:
    """The model's channels, the columns of the calibration's EMG arrays (the knee's seven by default)."""
    return tuple(getattr(model, "channels", CANONICAL_MUSCLES) or CANONICAL_MUSCLES)


def muscle_groups(model) -> dict[str, tuple[str, ...]]:
    """Group -> the model's muscles in it (driven only by the group's channels, crossing the joint)."""
    crossing = set(model.knee_muscles())
    out = {}
    for group, channels in group_channels(model).items():
        members = tuple(m for m, rule in model.muscle_map.rules.items()
                        if rule and set(rule) <= set(channels) and m in crossing)
        if members:
            out[group] = members
    return out


def parameter_set(model, *, strength: str = "groups", lengths: str = "groups", fit_lengths: bool = True,
                  fit_emg: bool = True, fit_shape: bool | None = None, gains: str = "relative", channels=None,
                  groups=None) -> list[Parameter]:
    """The parameters a calibration of ``model`` fits, in a fixed order.

    Parameters
    ----------
    model : KneeModel
    strength, lengths : {"groups", "muscles"}
        One strength (length) scale per muscle group (:data:`MUSCLE_GROUPS`) or per model muscle.
    fit_lengths : bool, default=True
        Fit optimal fibre and tendon slack length scales (False: strength only, e.g. when the
        trials are at one knee angle, which cannot place the torque-angle curve).
    fit_emg : bool, default=True
        Fit the EMG gains (False: the activations are taken as they are).
    fit_shape : bool, optional
        Fit the shape factor A (default: as ``fit_emg``).
    gains : {"relative", "absolute"}, default="relative"
        Relative: no gain for each group's reference channel (:data:`REFERENCE_CHANNELS`), whose
        scale its strength absorbs; absolute: a gain for every channel (see the module's text).
    channels : sequence of str, optional
        The channels recorded (gains only for those that drive a calibrated muscle).
    groups : sequence of str, optional
        Calibrate only these groups (:func:`group_channels`; default: every group the model has).
    """
    check_option("strength", strength, GROUPINGS)
    check_option("lengths", lengths, GROUPINGS)
    check_option("gains", gains, GAIN_MODES)
    fit_shape = fit_emg if fit_shape is None else fit_shape
    wanted = groups
    groups = muscle_groups(model)
    by_channel = group_channels(model)
    if wanted is not None:
        for name in wanted:
            check_option("groups", name, tuple(by_channel))
        groups = {name: members for name, members in groups.items() if name in wanted}
    if not groups:
        raise InputError(model.source, f"no muscle crossing the {getattr(model, 'joint', 'knee')} is driven by the "
                                       f"EMG channels ({', '.join(c for g in by_channel.values() for c in g)})")
    params: list[Parameter] = []

    def add(kind, grouping):
        low, high, _ = BOUNDS[kind]
        if grouping == "groups":
            for group, members in groups.items():
                params.append(Parameter(f"{kind}:{group}", kind, members, low, high))
        else:
            for members in groups.values():
                for muscle in members:
                    params.append(Parameter(f"{kind}:{muscle}", kind, (muscle,), low, high))

    add("strength", strength)
    if fit_lengths:
        add("optimal_fiber_length", lengths)
        add("tendon_slack_length", lengths)
    order = model_channels(model)
    recorded = set(order if channels is None else channels)
    if fit_emg:
        driving = {c for members in groups.values() for m in members for c in model.muscle_map.rules[m]}
        references = ({reference_channel(group, recorded, model=model) for group in groups} if gains == "relative"
                      else set())
        low, high, _ = BOUNDS["emg_gain"]
        for channel in order:
            if channel in driving and channel in recorded and channel not in references:
                params.append(Parameter(f"emg_gain:{channel}", "emg_gain", (channel,), low, high))
    if fit_shape:
        low, high, _ = BOUNDS["shape_factor"]
        params.append(Parameter("shape_factor", "shape_factor", (), low, high))
    return params


def reference_channel(group: str, recorded=None, *, model=None) -> str | None:
    """The channel of ``group`` whose gain relative gains keep at 1: on the knee extension
    :data:`REFERENCE_CHANNELS`; on another task the task's reference channel when it is in the
    group; else the group's first recorded channel (None when none is)."""
    channels = MUSCLE_GROUPS if model is None else group_channels(model)
    recorded = set(CANONICAL_MUSCLES if recorded is None else recorded)
    if model is None or is_knee_extension(model):
        preferred = REFERENCE_CHANNELS.get(group)
    else:
        preferred = model.task.reference_channel if model.task.reference_channel in channels[group] else None
    if preferred in recorded:
        return preferred
    return next((c for c in channels[group] if c in recorded), None)


#: The names of the groups by function (another task than the knee extension).
FUNCTIONAL_GROUPS = ("agonists", "antagonists")

__all__ = ["AT_BOUND_FRACTION", "BOUNDS", "FUNCTIONAL_GROUPS", "GAIN_MODES", "GENERIC", "GROUPINGS", "MUSCLE_GROUPS",
           "PRIOR_WIDTH", "Parameter", "REFERENCE_CHANNELS", "STRENGTH_RELATIVE_TO", "activation_from_emg",
           "group_channels", "is_knee_extension", "model_channels", "muscle_groups", "parameter_set",
           "reference_channel"]
