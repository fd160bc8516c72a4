"""No dynamometer: the maximal knee-extension torque-angle curve calibrated to normative values.

The built-in model's (gait2392's whole knee) maximal isometric extension torque peaks at 35
degrees of flexion at 236 N·m (3.1 N·m/kg of gait2392's 75.16 kg; ``synergysim model curves``)
and falls to 207 N·m at 60 degrees, while in vivo it peaks in mid-range. Šarabon et
al. (2021) pooled 411 studies (13,893 participants) of isometric knee strength into body-mass
normalised reference values per knee-angle condition; the 95 % confidence intervals of knee
extension torque for healthy adults (:data:`NORMATIVE_EXTENSION_NM_PER_KG`):

==========  ===================  ===================
condition   men (N·m/kg)         women (N·m/kg)
==========  ===================  ===================
extended    1.34-2.23            1.01-1.50
mid-range   2.92-3.45            2.08-2.74
flexed      2.50-3.06            2.04-2.71
==========  ===================  ===================

:func:`normative_targets` takes the middle of each interval times the subject's body mass and
places it at a representative knee angle of its condition (:data:`CONDITION_ANGLES_DEG`:
15, 60 and 90 degrees of flexion; the meta-analysis groups studies by condition, not by angle, so
these angles are synergysim's choice). :func:`calibrate_normative` then fits the quadriceps'
strength, optimal fibre length and tendon slack length scales (within the bounds of
:mod:`synergysim.calibration.parameters`) so that the model's maximal extension torque (RF VL VM
fully active, flexors at rest, minus the torque at rest) meets the three values: a documented
choice, never the default. Each value's residual is weighted by its uncertainty (the interval's
half-width / 1.96, :func:`normative_uncertainty`): the fit aims for the middle of each interval and
gives way where the meta-analysis is least precise (the extended knee), so the parameters' own 95 %
intervals follow from those of the normative values. The in-vivo values are net torques, which
antagonist co-activation lowers; the model's flexors are left at rest, so the calibrated
quadriceps are, if anything, a little weak.

Where it lands (the built-in knee, 80 kg, men): within all three normative intervals (2.14, 3.12
and 2.76 N·m/kg at 15, 60 and 90 degrees; peak 3.14 N·m/kg at 55 degrees), with the quadriceps'
tendon slack length on its upper bound (x1.15): the generic knee's ratio of extended to
mid-range torque is 1.04 (207 and 200 N·m), the normative one 0.56, which asks for a peak further
into flexion than CEINMS's tendon slack bounds allow (the fit reaches 0.69). The result's
notes say so (which parameter, which bound, and whether the curve is within each interval).

Reference
---------
Šarabon N, Kozinc Ž, Perman M (2021). Establishing reference values for isometric knee extension
and flexion strength. Front Physiol 12:767941.
"""

from __future__ import annotations

import math

import numpy as np

from synergysim.calibration.fit import Calibration, CalibrationTrials, calibrate
from synergysim.errors import InputError, check_option
from synergysim.recording import CANONICAL_MUSCLES

#: 95 % confidence intervals of isometric knee-extension torque, N·m per kg of body mass, healthy
#: adults (Šarabon et al. 2021, abstract and Results).
NORMATIVE_EXTENSION_NM_PER_KG: dict[str, dict[str, tuple[float, float]]] = {
    "male": {"extended": (1.34, 2.23), "mid-range": (2.92, 3.45), "flexed": (2.50, 3.06)},
    "female": {"extended": (1.01, 1.50), "mid-range": (2.08, 2.74), "flexed": (2.04, 2.71)},
}
#: The knee flexion (degrees) each condition's value is placed at (synergysim's choice, see above).
CONDITION_ANGLES_DEG: dict[str, float] = {"extended": 15.0, "mid-range": 60.0, "flexed": 90.0}
SEXES = tuple(NORMATIVE_EXTENSION_NM_PER_KG)
#: Body masses accepted, kg.
MASS_RANGE_KG = (20.0, 250.0)


def normative_targets(body_mass_kg: float, *, sex: str = "male") -> dict[float, float]:
    """Knee flexion angle (deg) -> normative maximal extension torque (N·m) for this body mass."""
    check_option("sex", sex, SEXES)
    if isinstance(body_mass_kg, bool) or not isinstance(body_mass_kg, (int, float)) or not math.isfinite(body_mass_kg) \
            or not MASS_RANGE_KG[0] <= body_mass_kg <= MASS_RANGE_KG[1]:
        raise InputError("body_mass_kg", f"expected a body mass of {MASS_RANGE_KG[0]:g}-{MASS_RANGE_KG[1]:g} kg, "
                                         f"got {body_mass_kg!r}")
    return {CONDITION_ANGLES_DEG[c]: 0.5 * (low + high) * float(body_mass_kg)
            for c, (low, high) in NORMATIVE_EXTENSION_NM_PER_KG[sex].items()}


def normative_uncertainty(body_mass_kg: float, *, sex: str = "male") -> dict[float, float]:
    """Knee flexion angle (deg) -> the standard deviation (N·m) the fit gives each normative value:
    its 95 % confidence interval's half-width / 1.96 times the body mass (the meta-analysis gives the
    mean only to within that interval)."""
    normative_targets(body_mass_kg, sex=sex)  # the same checks
    return {CONDITION_ANGLES_DEG[c]: 0.5 * (high - low) / 1.959964 * float(body_mass_kg)
            for c, (low, high) in NORMATIVE_EXTENSION_NM_PER_KG[sex].items()}


def normative_trials(body_mass_kg: float, *, sex: str = "male", subject: str = "normative") -> CalibrationTrials:
    """The normative maximal contractions as calibration trials (quadriceps fully active)."""
    targets = normative_targets(body_mass_kg, sex=sex)
    uncertainty = normative_uncertainty(body_mass_kg, sex=sex)
    angles = np.array(sorted(targets))
    full = np.array([1.0 if m in ("RF", "VL", "VM") else 0.0 for m in CANONICAL_MUSCLES])
    emg = np.tile(full, (len(angles), 1))
    return CalibrationTrials(
        subject=subject, recording=[f"normative ({sex}, {body_mass_kg:g} kg)"] * len(angles),
        trial=np.arange(1, len(angles) + 1), condition_angle_deg=angles, angle_deg=angles, emg=emg,
        activations=emg.copy(), torque_nm=np.array([targets[a] for a in angles]), channels=("RF", "VL", "VM"),
        torque_sd_nm=np.array([uncertainty[a] for a in angles]))


def calibrate_normative(model, body_mass_kg: float, *, sex: str = "male", subject: str = "normative",
                        osim_path=None) -> Calibration:
    """The model's quadriceps calibrated to the normative torque-angle curve (see the module's text).

    The returned :class:`Calibration` has EMG gains 1 and shape factor 0 (the study's activations
    drive it as they are); its ``fit`` is on the three normative values (OpenSim's torques).
    """
    from synergysim.calibration.parameters import is_knee_extension

    if not is_knee_extension(model):
        raise InputError("normative", f"the normative values (Šarabon et al. 2021) are the knee extension's, not the "
                                      f"{model.task.joint}'s {model.task.positive}")
    data = normative_trials(body_mass_kg, sex=sex, subject=subject)
    calibration = calibrate(model, data, groups=("quadriceps",), parameters="strength+lengths", osim_path=osim_path)
    calibration.parameter_set_reason = calibration.parameter_set_reason.replace(
        "asked for: [calibration] parameters", "the normative calibration's own set: the quadriceps' strength and "
        "lengths on the three normative values")
    calibration.notes.insert(0, f"calibrated to normative maximal knee-extension torques (Šarabon et al. 2021, "
                                f"healthy adult {'men' if sex == 'male' else 'women'}, {body_mass_kg:g} kg): "
                                + ", ".join(f"{t:.0f} N·m at {a:g} deg" for a, t in
                                            zip(data.angle_deg, data.torque_nm)))
    within = normative_agreement(calibration.predictions["predicted_nm"].to_numpy(), body_mass_kg, sex=sex)
    inside = [c for c, ok in within.items() if ok]
    outside = [c for c, ok in within.items() if not ok]
    where = (f"the calibrated curve lies within the normative 95 % interval of {', '.join(inside) or 'no condition'}"
             + (f" and outside that of {', '.join(outside)}" if outside else ""))
    calibration.notes = [n for n in calibration.notes if " ended on its " not in n]  # said below, with the why
    for row in calibration.parameters:
        if row["at_bound"]:
            bound = row["low"] if row["at_bound"] == "low" else row["high"]
            calibration.notes.append(
                f"{row['name']} is on its {row['at_bound']} bound {bound:g} ({row['source']}): the normative curve's "
                f"ratio of extended to mid-range torque ({_ratio(sex):.2f}, the model's {_model_ratio(calibration):.2f}) "
                f"asks to move the quadriceps' peak further into flexion than the bound allows; {where}")
    calibration.notes.append(where[0].upper() + where[1:])
    return calibration


def normative_agreement(torques_nm, body_mass_kg: float, *, sex: str = "male") -> dict[str, bool]:
    """Condition -> whether the torque (N·m, at :data:`CONDITION_ANGLES_DEG`, in their order
    extended, mid-range, flexed) lies within its normative 95 % interval times the body mass."""
    return {condition: bool(low * body_mass_kg <= float(t) <= high * body_mass_kg)
            for (condition, (low, high)), t in zip(NORMATIVE_EXTENSION_NM_PER_KG[sex].items(), torques_nm)}


def _ratio(sex: str) -> float:
    values = {c: 0.5 * (low + high) for c, (low, high) in NORMATIVE_EXTENSION_NM_PER_KG[sex].items()}
    return values["extended"] / values["mid-range"]


def _model_ratio(calibration: Calibration) -> float:
    table = calibration.predictions.set_index("angle_deg")["predicted_nm"]
    return float(table[CONDITION_ANGLES_DEG["extended"]] / table[CONDITION_ANGLES_DEG["mid-range"]])


__all__ = ["CONDITION_ANGLES_DEG", "NORMATIVE_EXTENSION_NM_PER_KG", "SEXES", "calibrate_normative",
           "normative_agreement", "normative_targets", "normative_trials", "normative_uncertainty"]
