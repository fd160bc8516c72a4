"""The OpenSim knee as the torque function the searches of :mod:`synergysim.evolve` take.

Glue only: the fast torque evaluator (:class:`~synergysim.protocol.fast.TorqueSurface`) has
``muscle_torque`` / ``gravity_moment``; this adds the knee's angle range and the forward
simulation (:func:`synergysim.model.release_knee`) for the dynamic evaluator. :mod:`synergysim.evolve`
sees only this object (a :class:`~synergysim.evolve.objective.KneeTorqueFunction`), never a model.
"""

from __future__ import annotations

import numpy as np

from synergysim.model import release_knee


class ModelKnee:
    """A :class:`KneeTorqueFunction` over a model's fast torque evaluator, with ``release``.

    Parameters
    ----------
    model : synergysim.model.KneeModel
    surface : object with ``muscle_torque(angle_deg, activations (..., 7))`` and ``gravity_moment``
    release_segment_s : float, default=2.0
        Forward-simulation time per segment of a release (the paper waited "a couple of seconds").
    settled_deg_s : float, default=0.05
        The knee has settled when its speed at the end of a segment is below this (deg/s).
    max_release_s : float, default=10.0
        Longest release; the angle reached then is returned.
    """

    def __init__(self, model, surface, *, release_segment_s: float = 2.0, settled_deg_s: float = 0.05, max_release_s: float = 10.0):
        self.model = model
        self.surface = surface
        self.release_segment_s = float(release_segment_s)
        self.settled_deg_s = float(settled_deg_s)
        self.max_release_s = float(max_release_s)
        self.angle_range_deg = tuple(float(v) for v in model.angle_range_deg)
        #: the task's channels: the order of the activations' last axis
        self.channels = tuple(model.channels)
        #: the channels acting in the task's direction, and the task's normalisation reference
        self.agonists = tuple(model.task.agonists)
        self.reference_channel = model.task.reference_channel
        #: +1 when a task-positive torque raises the joint angle (an elbow's flexion task), -1 when it
        #: lowers it (the knee's extension)
        self.torque_angle_sign = int(model.task.torque_sign)

    def muscle_torque(self, angle_deg, activations):
        return self.surface.muscle_torque(angle_deg, activations)

    def gravity_moment(self, angle_deg):
        return self.surface.gravity_moment(angle_deg)

    def gravity_spline(self):
        """The spline :meth:`gravity_moment` evaluates (the surface's, :meth:`TorqueSurface.gravity_spline`),
        or None when the surface has none."""
        spline = getattr(self.surface, "gravity_spline", None)
        return spline() if spline is not None else None

    def pattern_torques(self, activations, *, grid_deg=None, compiled: bool = True):
        """The fast evaluator's per-pattern torques (:meth:`TorqueSurface.pattern_torques`: the
        same torques as :meth:`muscle_torque`, each pattern's activation cells found once, the
        angles of ``grid_deg`` once), or None when the surface has none (the resting-angle
        search then calls :meth:`muscle_torque`)."""
        make = getattr(self.surface, "pattern_torques", None)
        return make(activations, grid_deg=grid_deg, compiled=compiled) if make is not None else None

    def release(self, start_angle_deg: float, activations, counter_torque_nm: float) -> float:
        """Final knee angle (deg) of forward dynamics with the knee free
        (:func:`synergysim.model.release_knee`), run in segments until it settles.

        A segment that ends with the knee still moving is followed by another from the angle
        reached, restarted at rest with the muscles re-equilibrated (the motion is slow by then).
        """
        pattern = self.model.activation_dict(activations)
        lo, hi = self.angle_range_deg
        angle = float(start_angle_deg)
        elapsed = 0.0
        while elapsed < self.max_release_s - 1e-9:
            segment = min(self.release_segment_s, self.max_release_s - elapsed)
            outcome = release_knee(self.model, angle, pattern, counter_torque_nm, duration_s=segment)
            elapsed += segment
            angle = float(np.clip(outcome.final_angle_deg, lo, hi))
            if abs(outcome.final_speed_deg_s) < self.settled_deg_s:
                break
        return angle


def knee_torque_function(model, surface=None) -> ModelKnee:
    """The torque function of a :class:`~synergysim.model.KneeModel` for the searches: its fast
    evaluator (``surface``, default :func:`~synergysim.protocol.fast.torque_surface`) and releases."""
    from synergysim.protocol.fast import torque_surface

    return ModelKnee(model, surface if surface is not None else torque_surface(model))
