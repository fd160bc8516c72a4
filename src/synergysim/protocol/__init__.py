"""Knee torque from activations, evaluated on the OpenSim model (:mod:`synergysim.model`).

- :func:`isometric_knee_torque`: the static method (knee held, ``equilibrateMuscles``);
- :func:`counter_torque_protocol`: the paper's method (knee released against a counter torque,
  increased until the knee holds its start angle; ramp or bisection);
- :func:`gravity_moment`: the knee moment of gravity on shank and foot;
- :class:`TorqueSurface`: a fast vectorised static evaluator (moment-arm and length tables from
  OpenSim, Thelen2003 equilibrium in numpy), held to :func:`isometric_knee_torque` by tests;
- :func:`release_knee`: forward dynamics with the knee free, to the resting angle.

Conventions: knee flexion in degrees (0 = straight), torques in N·m with extension positive,
activations in [0, 1].
"""

from __future__ import annotations

from synergysim.protocol.counter_torque import (
    CounterTorqueResult, ReleaseResult, counter_torque_protocol, release_knee,
)
from synergysim.protocol.fast import TorqueSurface, solve_thelen_equilibrium
from synergysim.protocol.gravity import gravity_moment
from synergysim.protocol.isometric import MuscleTorque, TorqueResult, isometric_knee_torque

__all__ = [
    "CounterTorqueResult", "MuscleTorque", "ReleaseResult", "TorqueResult", "counter_torque_protocol",
    "release_knee", "TorqueSurface", "gravity_moment", "isometric_knee_torque",
    "solve_thelen_equilibrium",
]
