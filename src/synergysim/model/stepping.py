"""The knee model advanced in fixed steps with given excitations: the body half of a closed loop.

:class:`KneeStepper` starts the knee at rest at an angle with the muscles in static equilibrium
and advances OpenSim by a step ``dt`` at a time. Each step takes the model muscles'
**excitations** (the controls of a ``PrescribedController``; OpenSim's own activation dynamics,
e.g. Thelen 2003's first-order model, turn them into activations) and returns a
:class:`BodySample`: per model muscle the fibre length (m), normalised fibre length, fibre velocity
(m/s), tendon force (N), activation, musculotendon length (m) and lengthening speed (m/s), and
the knee angle (flexion, degrees), speed (deg/s) and the
muscles' knee torque (N·m, extension positive) -- what spindle and tendon-organ afferents and a
recorder need.

The knee is

- ``"hold"``: locked at the angle (a dynamometer); the torque is measured;
- ``"release"``: free against a constant counter torque (N·m, positive flexes the knee), with the
  soft stops of :class:`synergysim.model.dynamics._DynamicModel`; :meth:`KneeStepper.release`
  frees a held knee mid-run;
- ``"prescribed"``: driven along a flexion trajectory (times s, degrees; linear in between), e.g. a
  ramp-and-hold stretch of the quadriceps.

One ``opensim.Manager`` is kept across steps (``manager.integrate(t_next)``); the controller's
``Constant`` functions are updated between steps, which OpenSim reads at the next evaluation of the
controls (checked against a manager re-initialised every step: the same torque within 1e-4 N·m
after a step change of excitation, integrator accuracy 1e-6). Only a change of the knee's lock
(:meth:`KneeStepper.release`) re-initialises the manager from the current state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from synergysim.errors import InputError
from synergysim.model._opensim import opensim_module
from synergysim.model.conventions import check_number
from synergysim.model.dynamics import COUNTER_ACTUATOR, _DynamicModel

#: How the knee moves in a :class:`KneeStepper`.
KNEE_MODES = ("hold", "release", "prescribed")
#: Integrator settings of :class:`KneeStepper` (see its ``accuracy`` and ``max_step_s``).
DEFAULT_ACCURACY = 1e-3
DEFAULT_MAX_STEP_S = 0.0025
#: Step sizes accepted by :meth:`KneeStepper.step`, s.
STEP_RANGE_S = (1e-4, 0.1)


@dataclass(frozen=True)
class BodySample:
    """The body after a step (arrays in :attr:`KneeStepper.muscles` order).

    Attributes
    ----------
    time_s : float
    knee_angle_deg : float
        Knee flexion, degrees (0 = straight).
    knee_speed_deg_s : float
        Flexion speed, deg/s.
    knee_torque_nm : float
        The muscles' knee torque, N·m, extension positive.
    muscles : tuple of str
        Model muscle names.
    fibre_length_m, normalised_fibre_length, fibre_velocity_m_s, tendon_force_n, activation : ndarray
        Per muscle: fibre length (m), fibre length / optimal fibre length, fibre velocity (m/s,
        lengthening positive), tendon force (N), activation in [0, 1]. A Thelen2003 muscle's fibre
        velocity comes from its inverse force-velocity curve, which divides by activation: near
        the minimum activation it carries the integrator's error magnified (0.1-1 m/s at
        accuracy 1e-3 to 1e-5 during an imposed stretch of a passive muscle).
    musculotendon_length_m, lengthening_speed_m_s : ndarray
        Per muscle: the path length (m) and its lengthening speed (m/s), exact kinematics of the
        knee's angle and speed.
    """

    time_s: float
    knee_angle_deg: float
    knee_speed_deg_s: float
    knee_torque_nm: float
    muscles: tuple
    fibre_length_m: np.ndarray
    normalised_fibre_length: np.ndarray
    fibre_velocity_m_s: np.ndarray
    tendon_force_n: np.ndarray
    activation: np.ndarray
    musculotendon_length_m: np.ndarray
    lengthening_speed_m_s: np.ndarray

    def muscle(self, name: str) -> dict:
        """One muscle's values by model name."""
        i = self.muscles.index(name)
        return {"fibre_length_m": float(self.fibre_length_m[i]),
                "normalised_fibre_length": float(self.normalised_fibre_length[i]),
                "fibre_velocity_m_s": float(self.fibre_velocity_m_s[i]),
                "tendon_force_n": float(self.tendon_force_n[i]), "activation": float(self.activation[i]),
                "musculotendon_length_m": float(self.musculotendon_length_m[i]),
                "lengthening_speed_m_s": float(self.lengthening_speed_m_s[i])}


class KneeStepper:
    """The knee model advanced in fixed steps with given muscle excitations.

    Parameters
    ----------
    model : KneeModel
    angle_deg : float
        Start knee flexion, degrees; in ``model.angle_range_deg``. For ``"prescribed"`` the
        trajectory's first angle is used and this must equal it.
    mode : {"hold", "release", "prescribed"}, default="hold"
    counter_torque_nm : float, default=0
        Constant counter torque of ``"release"``, N·m, positive flexes the knee.
    knee_motion : (times_s, angles_deg), optional
        The flexion trajectory of ``"prescribed"``: times start at 0 s and increase; linear in
        between (sampled every 2 ms and splined by OpenSim: corners round off within 2 ms); it
        must cover the whole run.
    excitations : mapping or array, optional
        Initial excitations (model muscle -> [0, 1]); the muscles start at these activations in
        static equilibrium (Thelen2003 and Millard2012 muscles clamp below at their minimum
        activation, 0.01 by default). Default 0.
    accuracy : float, default=1e-3
        OpenSim integrator accuracy (Runge-Kutta-Merson, OpenSim's default method).
    max_step_s : float, default=0.0025
        The integrator's largest step, s. With both defaults a 5 ms lockstep under fluctuating
        excitations costs about 0.3 s of wall time per simulated second and the knee torque stays
        within 0.2 N·m of an accuracy-1e-7 run; without the cap, rectus femoris' stiff passive
        fibre at deep flexion makes the explicit integrator ring (torque jumps of 10-30 N·m at
        90-110 deg, even at accuracy 1e-4).

    Examples
    --------
    >>> from synergysim.model import build_knee_model
    >>> model = build_knee_model()
    >>> stepper = KneeStepper(model, 60.0)
    >>> sample = stepper.step({"vas_lat_r": 1.0}, 0.05)
    >>> round(sample.knee_angle_deg, 6), bool(sample.activation[stepper.muscles.index("vas_lat_r")] > 0.9)
    (60.0, True)
    """

    def __init__(self, model, angle_deg: float, *, mode: str = "hold", counter_torque_nm: float = 0.0,
                 knee_motion=None, excitations=None, accuracy: float = DEFAULT_ACCURACY,
                 max_step_s: float = DEFAULT_MAX_STEP_S):
        if mode not in KNEE_MODES:
            raise InputError("mode", f"allowed values are {', '.join(map(repr, KNEE_MODES))}, but got {mode!r} instead")
        angle = model.check_angle(angle_deg)
        self.model = model
        self.mode = mode
        self._accuracy = check_number(accuracy, name="accuracy", low=1e-10, high=1e-2)
        self._max_step_s = check_number(max_step_s, name="max_step_s", low=1e-5, high=0.1, unit="s")
        self.counter_torque_nm = check_number(counter_torque_nm, name="counter_torque_nm", low=-1e5, high=1e5,
                                              unit="N·m")
        motion = None
        if mode == "prescribed":
            motion = _check_motion(model, knee_motion)
            if abs(motion[1][0] - angle) > 1e-9:
                raise InputError("knee_motion", f"the trajectory starts at {motion[1][0]:g} deg, not at "
                                                f"angle_deg={angle:g}")
        elif knee_motion is not None:
            raise InputError("knee_motion", f"only for mode 'prescribed', not {mode!r}")
        self._dyn = _DynamicModel(model, knee_motion=motion)
        osim_muscles = self._dyn.osim_model.getMuscles()
        present = {osim_muscles.get(i).getName() for i in range(osim_muscles.getSize())}
        #: The model muscles simulated (model order): the dynamic copy keeps the muscles that cross
        #: the knee or are driven (the others cannot move the knee).
        self.muscles = tuple(name for name in model.model_muscles if name in present)
        self._index = {name: i for i, name in enumerate(self.muscles)}
        self._osim_muscles = [osim_muscles.get(name) for name in self.muscles]
        #: Optimal fibre length (m), maximal isometric force (N) and tendon slack length (m) of each muscle.
        self.optimal_fibre_length_m = np.array([m.getOptimalFiberLength() for m in self._osim_muscles])
        self.max_isometric_force_n = np.array([m.getMaxIsometricForce() for m in self._osim_muscles])
        self.tendon_slack_length_m = np.array([m.getTendonSlackLength() for m in self._osim_muscles])
        constants = dict(zip(self._dyn.actuator_names, self._dyn._constants))
        self._controls = [constants[name] for name in self.muscles]
        self._excitation = self._check_excitations(excitations) if excitations is not None else np.zeros(len(self.muscles))
        counter = self.counter_torque_nm if mode == "release" else 0.0
        state = self._dyn.held_state(angle, dict(zip(self.muscles, self._excitation)), counter)
        self._held_arms = None
        if mode == "hold":
            self._dyn.knee.setLocked(state, True)
            self._held_arms = self._moment_arms(state)
        self._start(state)
        self._sample = self._read(self._manager.getState())

    # --- stepping ---------------------------------------------------------------------------------
    def _start(self, state) -> None:
        osim = opensim_module()
        self._state_owner = osim.State(state)
        manager = osim.Manager(self._dyn.osim_model)
        manager.setIntegratorAccuracy(self._accuracy)
        manager.setIntegratorMaximumStepSize(self._max_step_s)
        manager.initialize(self._state_owner)
        self._manager = manager

    @property
    def time_s(self) -> float:
        return self._sample.time_s

    @property
    def excitations(self) -> np.ndarray:
        """The excitations in force now (a copy), :attr:`muscles` order."""
        return self._excitation.copy()

    def sample(self) -> BodySample:
        """The body now (after the last step, or the start)."""
        return self._sample

    def step(self, excitations, dt_s: float) -> BodySample:
        """Hold ``excitations`` (model muscle -> [0, 1], or an array in :attr:`muscles` order;
        muscles not named keep theirs) for ``dt_s`` seconds and return the body at the end."""
        dt = float(dt_s)
        if not (STEP_RANGE_S[0] <= dt <= STEP_RANGE_S[1]):
            raise InputError("dt_s", f"expected a step between {STEP_RANGE_S[0]:g} and {STEP_RANGE_S[1]:g} s, got {dt_s!r}")
        if excitations is not None:
            values = self._check_excitations(excitations, partial=True)
            for i, (control, value) in enumerate(zip(self._controls, values)):
                if value != self._excitation[i]:
                    control.setValue(float(value))
            self._excitation = values
        state = self._manager.integrate(self._sample.time_s + dt)
        self._sample = self._read(state)
        return self._sample

    def release(self, counter_torque_nm: float) -> None:
        """Free a held knee, from now on against a constant counter torque (N·m, + flexes)."""
        if self.mode != "hold":
            raise InputError("mode", f"only a held knee can be released (this one is {self.mode!r})")
        counter = check_number(counter_torque_nm, name="counter_torque_nm", low=-1e5, high=1e5, unit="N·m")
        osim = opensim_module()
        state = osim.State(self._manager.getState())
        self._dyn.knee.setLocked(state, False)
        for name, constant in zip(self._dyn.actuator_names, self._dyn._constants):
            if name == COUNTER_ACTUATOR:
                constant.setValue(float(self.model.flexion_sign * counter))
        self.mode = "release"
        self._held_arms = None
        self.counter_torque_nm = counter
        self._start(state)

    # --- reading ----------------------------------------------------------------------------------
    def _check_excitations(self, excitations, *, partial: bool = False) -> np.ndarray:
        if isinstance(excitations, Mapping):
            values = self._excitation.copy() if partial else np.zeros(len(self.muscles))
            for name, value in excitations.items():
                if name not in self._index:
                    raise InputError("excitations", f"the model has no muscle {name!r}")
                values[self._index[name]] = value
        else:
            values = np.asarray(excitations, dtype=float)
            if values.shape != (len(self.muscles),):
                raise InputError("excitations", f"expected {len(self.muscles)} values (one per model muscle), "
                                                f"got shape {values.shape}")
            values = values.copy()
        if not np.all(np.isfinite(values)) or values.min(initial=0.0) < 0.0 or values.max(initial=0.0) > 1.0:
            raise InputError("excitations", "excitations must be numbers in [0, 1]")
        return values

    def _moment_arms(self, state) -> np.ndarray:
        """Knee moment arms (m, extension positive) of :attr:`muscles` in ``state``."""
        self._dyn.osim_model.realizePosition(state)
        knee = self._dyn.knee
        return -self.model.flexion_sign * np.array([m.computeMomentArm(state, knee) for m in self._osim_muscles])

    def _read(self, state) -> BodySample:
        dyn = self._dyn
        muscles = self._osim_muscles
        if self._held_arms is not None:  # a locked knee keeps its moment arms: no path recomputation
            dyn.osim_model.realizeDynamics(state)
            torque = float(self._held_arms @ np.array([m.getTendonForce(state) for m in muscles]))
        else:
            torque = dyn.muscle_torque(state)  # realises the state to Dynamics
        return BodySample(
            time_s=float(state.getTime()),
            knee_angle_deg=float(dyn.flexion_deg(state)),
            knee_speed_deg_s=float(self.model.flexion_sign * math.degrees(dyn.knee.getSpeedValue(state))),
            knee_torque_nm=float(torque),
            muscles=self.muscles,
            fibre_length_m=np.array([m.getFiberLength(state) for m in muscles]),
            normalised_fibre_length=np.array([m.getNormalizedFiberLength(state) for m in muscles]),
            fibre_velocity_m_s=np.array([m.getFiberVelocity(state) for m in muscles]),
            tendon_force_n=np.array([m.getTendonForce(state) for m in muscles]),
            activation=np.array([m.getActivation(state) for m in muscles]),
            musculotendon_length_m=np.array([m.getLength(state) for m in muscles]),
            lengthening_speed_m_s=np.array([m.getLengtheningSpeed(state) for m in muscles]),
        )


def _check_motion(model, knee_motion):
    if knee_motion is None:
        raise InputError("knee_motion", "mode 'prescribed' needs a knee trajectory (times_s, angles_deg)")
    try:
        times, angles = knee_motion
        times = np.asarray(times, dtype=float)
        angles = np.asarray(angles, dtype=float)
    except (TypeError, ValueError):
        raise InputError("knee_motion", "expected (times_s, angles_deg), two sequences of numbers") from None
    if times.ndim != 1 or times.shape != angles.shape or times.size < 2:
        raise InputError("knee_motion", "times_s and angles_deg must be 1-D, of the same length (at least 2)")
    if times[0] != 0.0 or np.any(np.diff(times) <= 0):
        raise InputError("knee_motion", "times must start at 0 s and increase")
    model.check_angle(angles, name="knee_motion")
    return _on_spline_grid(times, angles)


#: The interval of the grid on which :class:`~synergysim.model.dynamics._DynamicModel` samples a
#: prescribed path (``np.arange(t0, t_end, 0.002)`` joined with the given times), s.
_SPLINE_GRID_S = 0.002


def _on_spline_grid(times: np.ndarray, angles: np.ndarray):
    """The path linear between the given points, sampled on the dynamic model's own 2 ms grid.

    The dynamic model joins the given times with ``np.arange(t0, t_end, 0.002)`` and splines
    through the union; a given time a rounding error away from a grid time (0.12 and
    0.12000000000000001) makes a knot interval of 1e-17 s and the spline's speed meaningless
    (0 deg/s read in the middle of a ramp). Giving exactly that grid (plus the end) avoids it.
    """
    grid = np.arange(times[0], times[-1], _SPLINE_GRID_S)
    if times[-1] - grid[-1] < _SPLINE_GRID_S / 2:
        grid = grid[:-1]
    grid = np.append(grid, times[-1])
    return grid, np.interp(grid, times, angles)
