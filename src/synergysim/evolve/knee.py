"""The OpenSim knee as a :class:`~synergysim.evolve.objective.KneeTorqueFunction`.

Glue only: the fast torque evaluator of :mod:`synergysim.protocol` already has the protocol's
``muscle_torque`` / ``gravity_moment``; this adds the knee's angle range and the forward
simulation (``release_knee``) for the dynamic evaluator. :mod:`synergysim.protocol` is imported
inside the function, so :mod:`synergysim.evolve` never loads OpenSim by itself.
"""

from __future__ import annotations

import numpy as np

from synergysim.recording import CANONICAL_MUSCLES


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
        self.angle_range_deg = tuple(float(v) for v in getattr(surface, "angle_range_deg", model.angle_range_deg))

    def muscle_torque(self, angle_deg, activations):
        return self.surface.muscle_torque(angle_deg, activations)

    def gravity_moment(self, angle_deg):
        return self.surface.gravity_moment(angle_deg)

    def release(self, start_angle_deg: float, activations, counter_torque_nm: float) -> float:
        """Final knee angle (deg) of forward dynamics with the knee free
        (:func:`synergysim.protocol.release_knee`), run in segments until it settles.

        A segment that ends with the knee still moving is followed by another from the angle
        reached, restarted at rest with the muscles re-equilibrated (the motion is slow by then).
        """
        from synergysim.protocol import release_knee

        pattern = {m: float(v) for m, v in zip(CANONICAL_MUSCLES, np.asarray(activations, dtype=float))}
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


def model_knee(*, hip_flexion_deg: float = 0.0, model=None) -> ModelKnee:
    """The default OpenSim knee (``synergysim.model.build_knee_model``) with its fast evaluator."""
    from synergysim import protocol
    from synergysim.model import build_knee_model

    if model is None:
        model = build_knee_model(hip_flexion_deg=hip_flexion_deg)
    return ModelKnee(model, protocol.TorqueSurface(model))
