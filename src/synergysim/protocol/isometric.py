"""Static (isometric) knee torque: the knee held, activations set, muscle-tendon equilibrium solved.

Method 1 of the issue: OpenSim's ``equilibrateMuscles`` (Thelen2003: fibre and tendon forces equal
at zero fibre velocity), then knee torque = sum over muscles of moment arm x tendon force, knee
extension positive (N·m). Each muscle's activation, moment arm, tendon force, fibre length and
torque is reported.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Mapping



@dataclass(frozen=True)
class MuscleTorque:
    """One muscle's share of the knee torque.

    ``moment_arm_m`` is about the knee, extension positive (quadriceps > 0, hamstrings < 0);
    ``tendon_force_n`` in N; ``fibre_length_m`` in m; ``torque_nm`` = moment arm x tendon force.
    """

    muscle: str
    activation: float
    moment_arm_m: float
    tendon_force_n: float
    fibre_length_m: float
    torque_nm: float


@dataclass(frozen=True)
class TorqueResult:
    """Knee torque at one angle.

    ``knee_torque_nm`` is the muscle torque (all muscles of the model, extension positive, N·m);
    ``gravity_moment_nm`` the moment of gravity on the shank and foot at that angle (extension
    positive), not included in ``knee_torque_nm``; ``other_muscles_nm`` the passive torque of the
    model's muscles that are not canonical (0 for the built model).
    """

    angle_deg: float
    knee_torque_nm: float
    muscles: list[MuscleTorque]
    gravity_moment_nm: float
    other_muscles_nm: float = 0.0
    method: str = "static"
    extra: dict = field(default_factory=dict)

    def muscle(self, name: str) -> MuscleTorque:
        """The entry of one canonical muscle."""
        for entry in self.muscles:
            if entry.muscle == name:
                return entry
        raise KeyError(name)

    def to_dict(self) -> dict:
        """Plain JSON-able values."""
        data = asdict(self)
        data.update(data.pop("extra"))
        return data


def _set_activations(model, state, values):
    """Activation of every muscle of the OpenSim model: canonical ones from ``values``, others 0."""
    muscles = model.osim_model.getMuscles()
    by_name = {name: values[m] for m, name in model.muscle_names.items()}
    for i in range(muscles.getSize()):
        muscle = muscles.get(i)
        muscle.setActivation(state, float(by_name.get(muscle.getName(), 0.0)))


def isometric_knee_torque(model, angle_deg: float, activations: Mapping[str, float], *,
                          include_gravity: bool = True) -> TorqueResult:
    """Knee torque of the muscles with the knee held at ``angle_deg`` (OpenSim, equilibrated).

    Parameters
    ----------
    model : KneeModel
    angle_deg : float
        Knee flexion, degrees (0 = straight); must lie in ``model.angle_range_deg``.
    activations : mapping
        Muscle -> activation in [0, 1]; names canonical or aliases; missing muscles 0. (Thelen2003
        muscles clamp activation below at 0.01, OpenSim's minimum.)
    include_gravity : bool, default=True
        Also compute ``gravity_moment_nm`` (else NaN).

    Returns
    -------
    TorqueResult
        Muscle torque about the knee, extension positive, N·m, with each muscle's share.

    Examples
    --------
    >>> from synergysim.model import build_knee_model
    >>> result = isometric_knee_torque(build_knee_model(), 60, {"VL": 1.0})
    >>> 40 < result.knee_torque_nm < 100 and result.muscle("VL").moment_arm_m > 0.02
    True
    """
    angle = model.check_angle(angle_deg)
    values = model.check_activations(activations)
    osim_model = model.osim_model
    state = model.state
    model.set_knee_angle(state, angle)
    coordinate = model.knee()
    _set_activations(model, state, values)
    osim_model.equilibrateMuscles(state)
    osim_model.realizeDynamics(state)

    canonical_of = {name: m for m, name in model.muscle_names.items()}
    entries = {}
    other = 0.0
    muscles = osim_model.getMuscles()
    knee_muscles = set(model.knee_muscles())
    extension = -model.flexion_sign
    for i in range(muscles.getSize()):
        muscle = muscles.get(i)
        name = muscle.getName()
        canonical = canonical_of.get(name)
        if canonical is None and name not in knee_muscles:
            continue
        moment_arm = extension * muscle.computeMomentArm(state, coordinate)
        force = muscle.getTendonForce(state)
        if canonical is None:
            other += moment_arm * force
            continue
        entries[canonical] = MuscleTorque(
            muscle=canonical, activation=values[canonical], moment_arm_m=float(moment_arm),
            tendon_force_n=float(force), fibre_length_m=float(muscle.getFiberLength(state)),
            torque_nm=float(moment_arm * force),
        )
    ordered = [entries[m] for m in model.muscles if m in entries]
    total = sum(e.torque_nm for e in ordered) + other
    gravity = float("nan")
    if include_gravity:
        from synergysim.protocol.gravity import gravity_moment

        gravity = gravity_moment(model, angle)
    return TorqueResult(angle_deg=angle, knee_torque_nm=float(total), muscles=ordered,
                        gravity_moment_nm=gravity, other_muscles_nm=float(other))
