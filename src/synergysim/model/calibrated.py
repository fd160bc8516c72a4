"""A calibrated knee model: per-muscle scales of the Hill-muscle parameters applied through OpenSim.

Subject-specific EMG-informed models scale three parameters of each muscle (Lloyd & Besier 2003;
Pizzolato et al. 2015, CEINMS): the maximal isometric force (the "strength coefficient"), the
optimal fibre length and the tendon slack length. :func:`scaled_knee_model` copies a
:class:`~synergysim.model.KneeModel`'s OpenSim model, multiplies those parameters of the named
muscles by the given scales (``Muscle.setMaxIsometricForce``, ``setOptimalFiberLength``,
``setTendonSlackLength``), writes it as an ``.osim`` file and loads that file back as a
:class:`KneeModel` (same knee coordinate, flexion sign, held hip and ankle, muscle map), so the
calibrated model is an ordinary OpenSim model the GUI opens and every part of synergysim drives.

Which scales to apply, and within which bounds, is the calibration's business
(:mod:`synergysim.calibration`); this module only checks that a scale is a positive finite number
within :data:`SANE_SCALE` (a factor that no physiological calibration reaches, guarding against
a unit slip such as a percentage given as a factor).

References
----------
Lloyd DG, Besier TF (2003). An EMG-driven musculoskeletal model to estimate muscle forces and knee
joint moments in vivo. J Biomech 36:765-776.
Pizzolato C et al. (2015). CEINMS: a toolbox to investigate the influence of different neural
control solutions on the prediction of muscle excitation and joint moments during dynamic motor
tasks. J Biomech 48:3929-3936.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from synergysim.errors import InputError
from synergysim.model._opensim import opensim_module

#: Scales outside this range are refused as a slip (the physiological bounds of a calibration are
#: far narrower: strength 0.5-2.5, lengths within +-20 %).
SANE_SCALE = (0.1, 10.0)


@dataclass(frozen=True)
class MuscleScales:
    """Factors on one muscle's maximal isometric force, optimal fibre length and tendon slack length."""

    max_isometric_force: float = 1.0
    optimal_fiber_length: float = 1.0
    tendon_slack_length: float = 1.0

    def as_dict(self) -> dict:
        return {"max_isometric_force": self.max_isometric_force, "optimal_fiber_length": self.optimal_fiber_length,
                "tendon_slack_length": self.tendon_slack_length}


def _as_scales(name: str, value) -> MuscleScales:
    if isinstance(value, MuscleScales):
        scales = value
    elif isinstance(value, Mapping):
        unknown = set(value) - set(MuscleScales().as_dict())
        if unknown:
            raise InputError("scales", f"muscle {name}: unknown scale(s) {', '.join(sorted(map(str, unknown)))}; "
                                       "allowed are max_isometric_force, optimal_fiber_length, tendon_slack_length")
        scales = MuscleScales(**{k: value[k] for k in value})
    else:
        raise InputError("scales", f"muscle {name}: expected a mapping of scales, got {value!r}")
    for key, factor in scales.as_dict().items():
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not math.isfinite(float(factor)) \
                or not SANE_SCALE[0] <= float(factor) <= SANE_SCALE[1]:
            raise InputError("scales", f"muscle {name}: {key} scale must be a number in {SANE_SCALE[0]:g}-"
                                       f"{SANE_SCALE[1]:g}, got {factor!r}")
    return scales


def muscle_parameters(model, names=None) -> dict[str, dict]:
    """Maximal isometric force (N), optimal fibre length (m) and tendon slack length (m) of the
    named muscles of a :class:`KneeModel` (all muscles by default)."""
    muscles = model.osim_model.getMuscles()
    names = model.model_muscles if names is None else names
    out = {}
    for name in names:
        if name not in model.model_muscles:
            raise InputError("scales", f"the model has no muscle {name!r}")
        muscle = muscles.get(name)
        out[name] = {"max_isometric_force": float(muscle.getMaxIsometricForce()),
                     "optimal_fiber_length": float(muscle.getOptimalFiberLength()),
                     "tendon_slack_length": float(muscle.getTendonSlackLength())}
    return out


def scaled_knee_model(model, scales: Mapping[str, object], path):
    """A copy of ``model`` with the named muscles' parameters scaled, written to ``path`` and
    loaded back.

    Parameters
    ----------
    model : KneeModel
        The model to calibrate (built or loaded); it is not changed.
    scales : mapping
        Model muscle name -> :class:`MuscleScales` or a mapping with any of
        ``max_isometric_force``, ``optimal_fiber_length``, ``tendon_slack_length`` (factors,
        default 1). Muscles not named keep their parameters.
    path : path
        The ``.osim`` file to write (its folder must exist).

    Returns
    -------
    KneeModel
        Loaded from ``path`` (:func:`synergysim.model.load_model`) on ``model``'s task (its
        joint, direction and channels; the knee's coordinate and flexion sign), with its held hip
        and ankle angles and muscle-map overrides; its ``source`` is ``path``.
    """
    path = Path(path)
    if path.suffix.lower() != ".osim":
        raise InputError(path, "the calibrated model file must end in .osim")
    if not path.parent.is_dir():
        raise InputError(path, f"folder {path.parent} does not exist")
    checked = {name: _as_scales(name, value) for name, value in scales.items()}
    for name in checked:
        if name not in model.model_muscles:
            raise InputError("scales", f"the model has no muscle {name!r} (its muscles: {', '.join(model.model_muscles)})")
    osim = opensim_module()
    copy = osim.Model(model.osim_model)
    muscles = copy.getMuscles()
    for name, factor in checked.items():
        muscle = muscles.get(name)
        muscle.setMaxIsometricForce(muscle.getMaxIsometricForce() * factor.max_isometric_force)
        muscle.setOptimalFiberLength(muscle.getOptimalFiberLength() * factor.optimal_fiber_length)
        muscle.setTendonSlackLength(muscle.getTendonSlackLength() * factor.tendon_slack_length)
    try:
        copy.finalizeConnections()
        copy.initSystem()
        copy.printToXML(str(path))
    except Exception as error:  # OpenSim raises RuntimeError with its own message
        text = str(error).strip().splitlines()
        raise InputError(path, f"OpenSim could not write the calibrated model ({text[0] if text else error})") from None
    return _reloaded_on_task(model, path)


def _reloaded_on_task(model, path):
    """The ``.osim`` at ``path`` loaded on ``model``'s task: the knee's coordinate and flexion sign
    as they are; another task's joint, direction and channels; the held hip and ankle angles and
    the muscle-map overrides of ``model``."""
    from synergysim.model.knee_model import load_model
    from synergysim.task import JOINTS

    task, user_map = model.task, model._recipe[2].get("muscle_map")
    if task.is_knee:
        return load_model(path, knee_coordinate=model.knee_coordinate, flexion_sign=model.flexion_sign,
                          hip_flexion_deg=model.hip_flexion_deg, ankle_deg=model.ankle_deg, muscle_map=user_map,
                          task=task.positive, channels=task.channels)
    return load_model(path, joint=task.joint if task.joint in JOINTS else model.knee_coordinate, task=task.positive,
                      channels=task.channels, hip_flexion_deg=model.hip_flexion_deg, ankle_deg=model.ankle_deg,
                      muscle_map=user_map)


__all__ = ["MuscleScales", "SANE_SCALE", "muscle_parameters", "scaled_knee_model"]
