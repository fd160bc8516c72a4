"""Knee torque from activations, built from the model's queries (:mod:`synergysim.model`).

- :func:`isometric_knee_torque`: the static method (knee held, ``equilibrateMuscles``);
- :func:`counter_torque_protocol`: the paper's method (knee released against a counter torque,
  increased until the knee holds its start angle; ramp or bisection);
- :func:`gravity_moment`: the knee moment of gravity on shank and foot;
- :class:`TorqueSurface`: a fast vectorised static evaluator (moment-arm and length tables from
  OpenSim; Thelen2003 equilibrium in numpy, other muscle classes tabled from OpenSim's own
  equilibrium), held to :func:`isometric_knee_torque` by tests; :func:`torque_surface` caches one
  per model; its :class:`PatternTorques` (``TorqueSurface.pattern_torques``) evaluates fixed
  patterns at many angles with each pattern placed in the tables once (the resting-angle search);
- :func:`knee_torque_function`: the torque function the searches of :mod:`synergysim.evolve` take;
- :func:`release_knee`: forward dynamics with the knee free (from :mod:`synergysim.model`).

Conventions: knee flexion in degrees (0 = straight), torques in N·m with extension positive,
activations in [0, 1].
"""

from __future__ import annotations

from synergysim.protocol.counter_torque import (
    COUNTER_TORQUE_SEARCHES, CounterTorqueResult, ReleaseResult, counter_torque_protocol, release_knee,
)
from synergysim.protocol.fast import PatternTorques, TorqueSurface, solve_thelen_equilibrium, torque_surface
from synergysim.protocol.gravity import gravity_moment, holding_counter_torque
from synergysim.protocol.isometric import MuscleTorque, TorqueResult, isometric_knee_torque
from synergysim.protocol.torque_function import ModelKnee, knee_torque_function

#: How a trial's knee torque is computed: the static solve or the paper's counter-torque protocol.
TORQUE_METHODS = ("static", "counter-torque")

__all__ = [
    "COUNTER_TORQUE_SEARCHES", "CounterTorqueResult", "ModelKnee", "MuscleTorque", "PatternTorques", "ReleaseResult",
    "TORQUE_METHODS", "TorqueResult", "TorqueSurface", "counter_torque_protocol", "gravity_moment",
    "holding_counter_torque",
    "isometric_knee_torque", "knee_torque_function", "release_knee", "solve_thelen_equilibrium", "torque_surface",
]
