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
    release_duration_s : float, default=3.0
        Forward-simulation time per release (the paper waited "a couple of seconds").
    """

    def __init__(self, model, surface, *, release_duration_s: float = 3.0):
        self.model = model
        self.surface = surface
        self.release_duration_s = float(release_duration_s)
        self.angle_range_deg = tuple(float(v) for v in getattr(surface, "angle_range_deg", model.angle_range_deg))

    def muscle_torque(self, angle_deg, activations):
        return self.surface.muscle_torque(angle_deg, activations)

    def gravity_moment(self, angle_deg):
        return self.surface.gravity_moment(angle_deg)

    def release(self, start_angle_deg: float, activations, counter_torque_nm: float) -> float:
        """Final knee angle (deg) after ``release_duration_s`` of forward dynamics, knee free."""
        from synergysim.protocol import release_knee

        pattern = {m: float(v) for m, v in zip(CANONICAL_MUSCLES, np.asarray(activations, dtype=float))}
        outcome = release_knee(self.model, start_angle_deg, pattern, counter_torque_nm, duration_s=self.release_duration_s)
        for name in ("final_angle_deg", "resting_angle_deg", "angle_deg"):
            if hasattr(outcome, name):
                return float(getattr(outcome, name))
        return float(outcome)


def model_knee(*, hip_flexion_deg: float = 0.0, model=None) -> ModelKnee:
    """The default OpenSim knee (``synergysim.model.build_knee_model``) with its fast evaluator."""
    from synergysim import protocol
    from synergysim.model import build_knee_model

    if model is None:
        model = build_knee_model(hip_flexion_deg=hip_flexion_deg)
    return ModelKnee(model, protocol.TorqueSurface(model))
