"""The paper's counter-torque protocol, and releasing the knee (forward dynamics).

Feldotto et al. (2022), "From Muscle Activation to Simulation Control": the simulator cannot
measure a muscle torque directly, so the leg is held at the angle, the muscles are activated, the
knee is released against a counter torque, and the counter torque is increased until the knee
holds its start angle (increasing torques after Beltman et al. 2004). The counter torque then
balances the muscles and gravity: muscle torque = counter torque - gravity moment.

Each trial starts from the held angle with the muscles in equilibrium (``equilibrateMuscles``),
releases the knee with a constant counter torque (an OpenSim ``CoordinateActuator`` on the knee)
and integrates a short window; the sign of the knee's displacement says whether the counter torque
was too small (the knee extends) or too large (it flexes). ``search="ramp"`` increases the torque
in steps (the paper's iterative increase; a fine ramp after the first overshoot), ``"bisection"``
halves a bracket; both end with a linear interpolation of the displacement between the last two
trials.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Mapping

import numpy as np

from synergysim.errors import InputError, check_option
from synergysim.model._opensim import opensim_module

#: Name of the counter-torque actuator added to the dynamic copy of the model.
COUNTER_ACTUATOR = "knee_counter_torque"
_CONTROLLER = "synergysim_controls"


@dataclass(frozen=True)
class CounterTorqueResult:
    """Result of :func:`counter_torque_protocol` (N·m, extension positive for the torques).

    ``counter_torque_nm`` is the torque applied against the muscles (positive = flexing the knee)
    that holds the knee at ``angle_deg``; ``muscle_torque_nm`` = counter torque - gravity moment;
    ``trials`` lists (counter torque N·m, knee displacement deg, flexion positive) of every
    simulation run.
    """

    angle_deg: float
    counter_torque_nm: float
    muscle_torque_nm: float
    gravity_moment_nm: float
    search: str
    n_simulations: int
    window_s: float
    trials: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ReleaseResult:
    """Trajectory of the released knee: times (s), knee flexion angles (deg), final angle."""

    start_angle_deg: float
    counter_torque_nm: float
    times_s: np.ndarray
    angles_deg: np.ndarray
    final_angle_deg: float
    final_speed_deg_s: float

    def to_dict(self) -> dict:
        return {
            "start_angle_deg": self.start_angle_deg, "counter_torque_nm": self.counter_torque_nm,
            "times_s": self.times_s.tolist(), "angles_deg": self.angles_deg.tolist(),
            "final_angle_deg": self.final_angle_deg, "final_speed_deg_s": self.final_speed_deg_s,
        }


class _DynamicModel:
    """A copy of the knee model with a knee counter-torque actuator, constant controls and soft
    knee limits, initialised once; controls change without re-initialising."""

    def __init__(self, model):
        osim = opensim_module()
        self.model = model
        copy = osim.Model(model.osim_model)
        copy.setName(model.osim_model.getName() + "_dynamic")
        actuator = osim.CoordinateActuator(model.knee_coordinate)
        actuator.setName(COUNTER_ACTUATOR)
        actuator.setOptimalForce(1.0)
        actuator.setMinControl(-1e6)
        actuator.setMaxControl(1e6)
        copy.addForce(actuator)
        knee = copy.getCoordinateSet().get(model.knee_coordinate)
        high, low = math.degrees(knee.getRangeMax()), math.degrees(knee.getRangeMin())
        # soft stops at the ends of the knee's range (model units: degrees), 2 deg transition
        limit = osim.CoordinateLimitForce(model.knee_coordinate, high, 20.0, low, 20.0, 0.05, 2.0)
        limit.setName("knee_range_limit")
        copy.addForce(limit)
        controller = osim.PrescribedController()
        controller.setName(_CONTROLLER)
        actuators = copy.getActuators()
        self.actuator_names = [actuators.get(i).getName() for i in range(actuators.getSize())]
        for i in range(actuators.getSize()):
            controller.addActuator(actuators.get(i))
            function = osim.Constant(0.0)
            function.thisown = False
            controller.prescribeControlForActuator(actuators.get(i).getName(), function)
        copy.addController(controller)
        self.osim_model = copy
        self.state0 = copy.initSystem()
        self.knee = copy.getCoordinateSet().get(model.knee_coordinate)
        functions = osim.PrescribedController.safeDownCast(copy.getControllerSet().get(_CONTROLLER)).upd_ControlFunctions()
        self._constants = [osim.Constant.safeDownCast(functions.get(i)) for i in range(functions.getSize())]

    def held_state(self, angle_deg, values, counter_torque_nm):
        """A state at the held angle, muscles activated and equilibrated, controls set."""
        osim = opensim_module()
        model = self.model
        activation_of = {name: values.get(m, 0.0) for m, name in model.muscle_names.items()}
        for name, constant in zip(self.actuator_names, self._constants):
            if name == COUNTER_ACTUATOR:
                # counter torque flexes: generalized force along flexion = +C
                constant.setValue(float(model.flexion_sign * counter_torque_nm))
            else:
                constant.setValue(float(activation_of.get(name, 0.0)))
        state = osim.State(self.state0)
        state.setTime(0.0)
        self.knee.setValue(state, model.coordinate_value(angle_deg))
        state.updU().setToZero()
        muscles = self.osim_model.getMuscles()
        for i in range(muscles.getSize()):
            muscle = muscles.get(i)
            muscle.setActivation(state, float(activation_of.get(muscle.getName(), 0.0)))
        self.osim_model.equilibrateMuscles(state)
        return state

    def flexion_deg(self, state):
        return self.model.flexion_sign * math.degrees(self.knee.getValue(state))

    def integrate(self, state, duration_s, *, chunks=1, stop_beyond_deg=None, accuracy=1e-7):
        """Integrate from ``state``; returns (times, flexion angles) at chunk ends (incl. start)."""
        osim = opensim_module()
        manager = osim.Manager(self.osim_model)
        manager.setIntegratorAccuracy(accuracy)
        manager.initialize(state)
        start = self.flexion_deg(state)
        times, angles = [0.0], [start]
        for k in range(1, chunks + 1):
            current = manager.integrate(duration_s * k / chunks)
            times.append(current.getTime())
            angles.append(self.flexion_deg(current))
            if stop_beyond_deg is not None and abs(angles[-1] - start) > stop_beyond_deg:
                break
        # the manager owns ``current``: hand back a copy that outlives it
        return np.array(times), np.array(angles), osim.State(current)


def _dynamic(model) -> _DynamicModel:
    cached = getattr(model, "_dynamic_cache", None)
    if cached is None:
        cached = _DynamicModel(model)
        model._dynamic_cache = cached
    return cached


def _displacement(dyn, angle, values, counter, window_s):
    """Knee displacement (deg, flexion positive) after ``window_s`` with a constant counter torque;
    stops early once the knee has clearly moved (the sign is what matters)."""
    state = dyn.held_state(angle, values, counter)
    _, angles, _ = dyn.integrate(state, window_s, chunks=5, stop_beyond_deg=1.0)
    return float(angles[-1] - angles[0])


def _interpolate(c_low, d_low, c_high, d_high):
    if d_high == d_low:
        return 0.5 * (c_low + c_high)
    return c_low + (c_high - c_low) * (-d_low) / (d_high - d_low)


def counter_torque_protocol(model, angle_deg: float, activations: Mapping[str, float], *,
                            search: str = "bisection", window_s: float = 0.05, tolerance_nm: float = 0.05,
                            ramp_step_nm: float = 10.0, max_simulations: int = 200) -> CounterTorqueResult:
    """The counter torque that holds the knee at ``angle_deg`` against the activated muscles.

    Parameters
    ----------
    model : KneeModel
    angle_deg : float
        Knee flexion held at the start, degrees.
    activations : mapping
        Muscle -> activation in [0, 1] (canonical names or aliases; missing muscles 0).
    search : {"bisection", "ramp"}, default="bisection"
        "ramp": increase the counter torque from 0 in steps of ``ramp_step_nm`` until the knee no
        longer extends (the paper), then again in steps of a tenth from the last step below;
        "bisection": halve a bracket of constant torques until narrower than ``tolerance_nm``.
    window_s : float, default=0.05
        Simulated time of each trial, s.
    tolerance_nm : float, default=0.05
        Bracket width at which the bisection stops, N·m.
    ramp_step_nm : float, default=10
        Coarse ramp step, N·m.
    max_simulations : int, default=200

    Returns
    -------
    CounterTorqueResult
        ``muscle_torque_nm`` agrees with :func:`isometric_knee_torque` (tests hold it within 3%).
    """
    check_option("search", search, ("bisection", "ramp"))
    angle = model.check_angle(angle_deg)
    values = model.check_activations(activations)
    for name, value, low, high in (("window_s", window_s, 1e-3, 2.0), ("tolerance_nm", tolerance_nm, 1e-4, 50.0),
                                   ("ramp_step_nm", ramp_step_nm, 0.1, 500.0)):
        if not (isinstance(value, (int, float)) and low <= value <= high):
            raise InputError(name, f"expected a number between {low:g} and {high:g}, got {value!r}")
    dyn = _dynamic(model)
    trials = []

    def run(counter):
        if len(trials) >= max_simulations:
            raise InputError("max_simulations", f"no holding counter torque found in {max_simulations} simulations")
        displacement = _displacement(dyn, angle, values, counter, window_s)
        trials.append((float(counter), displacement))
        return displacement

    # displacement < 0: the knee extends (counter torque too small); > 0: it flexes (too large)
    d0 = run(0.0)
    if d0 == 0.0:
        counter = 0.0
    elif search == "ramp":
        direction = 1.0 if d0 < 0 else -1.0
        step = ramp_step_nm * direction
        c_prev, d_prev = 0.0, d0
        for fine in (False, True):
            while True:
                c_next = c_prev + (step / 10.0 if fine else step)
                d_next = run(c_next)
                if (d_next >= 0) == (direction > 0) or d_next == 0.0:
                    break
                c_prev, d_prev = c_next, d_next
        counter = _interpolate(c_prev, d_prev, c_next, d_next)
    else:
        c_a, d_a = 0.0, d0
        step = 50.0 if d0 < 0 else -50.0
        c_b = step
        d_b = run(c_b)
        while (d_b < 0) == (d_a < 0) and d_b != 0.0:
            c_a, d_a = c_b, d_b
            step *= 2.0
            c_b = c_a + step
            d_b = run(c_b)
        while abs(c_b - c_a) > tolerance_nm and d_b != 0.0:
            c_mid = 0.5 * (c_a + c_b)
            d_mid = run(c_mid)
            if (d_mid < 0) == (d_a < 0):
                c_a, d_a = c_mid, d_mid
            else:
                c_b, d_b = c_mid, d_mid
        counter = c_b if d_b == 0.0 else _interpolate(c_a, d_a, c_b, d_b)
    from synergysim.protocol.gravity import gravity_moment

    gravity = gravity_moment(model, angle)
    return CounterTorqueResult(
        angle_deg=angle, counter_torque_nm=float(counter), muscle_torque_nm=float(counter - gravity),
        gravity_moment_nm=float(gravity), search=search, n_simulations=len(trials), window_s=float(window_s),
        trials=trials,
    )


def release_knee(model, start_angle_deg: float, activations: Mapping[str, float], counter_torque_nm: float, *,
                 duration_s: float = 1.0, sample_s: float = 0.01) -> ReleaseResult:
    """Forward dynamics with the knee free: where does the leg go?

    The knee starts at rest at ``start_angle_deg`` (flexion, degrees) with the muscles activated
    (held constant) and in equilibrium, and moves under muscles, gravity and a constant counter
    torque (N·m, positive = flexing) for ``duration_s``; soft stops hold it inside its range.

    Returns
    -------
    ReleaseResult
        Knee flexion angle every ``sample_s`` seconds, the final angle and speed (deg, deg/s).
    """
    angle = model.check_angle(start_angle_deg, source="start_angle_deg")
    values = model.check_activations(activations)
    try:
        counter = float(counter_torque_nm)
    except (TypeError, ValueError):
        raise InputError("counter_torque_nm", f"expected a number of N·m, got {counter_torque_nm!r}") from None
    if not math.isfinite(counter):
        raise InputError("counter_torque_nm", "must be finite")
    if not (isinstance(duration_s, (int, float)) and 1e-3 <= duration_s <= 30.0):
        raise InputError("duration_s", f"expected 0.001 to 30 s, got {duration_s!r}")
    dyn = _dynamic(model)
    state = dyn.held_state(angle, values, counter)
    chunks = max(1, int(round(duration_s / sample_s)))
    times, angles, final = dyn.integrate(state, duration_s, chunks=chunks, accuracy=1e-6)
    speed = model.flexion_sign * math.degrees(dyn.knee.getSpeedValue(final))
    return ReleaseResult(start_angle_deg=angle, counter_torque_nm=counter, times_s=times, angles_deg=angles,
                         final_angle_deg=float(angles[-1]), final_speed_deg_s=float(speed))


__all__ = ["CounterTorqueResult", "ReleaseResult", "counter_torque_protocol", "release_knee"]
