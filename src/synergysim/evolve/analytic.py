"""An analytic knee whose torque is linear in the activations, with answers known in closed form.

``muscle_torque(angle, a) = sum_i a_i * peak_i * shape_i(angle)`` with ``shape_i`` a Gaussian in
the flexion angle. Being linear in ``a``, the reachable torque range, the per-muscle activation
ranges over a torque level set (linear programs), and the static-optimisation optimum (a_i
proportional to the positive moment weights for sum a^2, to their square roots for sum a^3) are
known exactly, so the searches of :mod:`synergysim.evolve` can be held to them. It is a stand-in
for tests and examples, not a model of a knee: use :mod:`synergysim.protocol` for that.

Default numbers are of the right order for an adult knee: peak isometric extension torque about
210 N·m near 60-70 deg of flexion (Knapik et al. 1983, Phys Ther 63:938-947), flexion
torque about 95 N·m, and a shank+foot of 3.5 kg with its centre of mass 0.25 m from the knee
(Winter 2009, Biomechanics and Motor Control of Human Movement, Table 4.1, for a 75 kg adult).
The tibialis anterior does not cross the knee, so its knee torque is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from synergysim.recording import CANONICAL_MUSCLES


def _default_peaks():
    # N·m at full activation at the shape's peak; extensors positive (RF VL VM), flexors negative
    return np.array([50.0, 90.0, 70.0, -25.0, -40.0, -30.0, 0.0])


def _default_peak_angles():
    return np.array([65.0, 65.0, 65.0, 30.0, 30.0, 20.0, 0.0])


@dataclass
class LinearKneeTorque:
    """Knee torque linear in activations; satisfies :class:`~synergysim.evolve.objective.KneeTorqueFunction`.

    Parameters
    ----------
    peak_torque_nm : array of shape (7,)
        Torque of each muscle at full activation at its best angle (N·m, extension positive).
    peak_angle_deg : array of shape (7,)
        Flexion angle of each muscle's peak (degrees).
    width_deg : float, default=55.0
        Width of the Gaussian torque-angle shape (degrees).
    weight_moment_nm : float, default=8.6
        ``m g d`` of the shank and foot (N·m); the gravity moment is
        ``-weight_moment_nm * cos(angle)`` (seated: the horizontal shank at 0 deg pulls into flexion).
    angle_range_deg : (float, float), default=(0, 120)
    inertia_kgm2 : float, default=0.35
        Shank+foot moment of inertia about the knee (kg·m²), for :meth:`release`.
    damping_nms_per_rad : float, default=6.0
        Viscous knee damping (N·m·s/rad), for :meth:`release`.
    """

    peak_torque_nm: np.ndarray = field(default_factory=_default_peaks)
    peak_angle_deg: np.ndarray = field(default_factory=_default_peak_angles)
    width_deg: float = 55.0
    weight_moment_nm: float = 8.6
    angle_range_deg: tuple[float, float] = (0.0, 120.0)
    inertia_kgm2: float = 0.35
    damping_nms_per_rad: float = 6.0
    muscles: tuple[str, ...] = CANONICAL_MUSCLES

    def __post_init__(self):
        self.peak_torque_nm = np.asarray(self.peak_torque_nm, dtype=float)
        self.peak_angle_deg = np.asarray(self.peak_angle_deg, dtype=float)

    def weights(self, angle_deg) -> np.ndarray:
        """Torque per unit activation of each muscle at ``angle_deg``: shape ``(..., 7)`` (N·m)."""
        angle = np.asarray(angle_deg, dtype=float)[..., None]
        return self.peak_torque_nm * np.exp(-(((angle - self.peak_angle_deg) / self.width_deg) ** 2))

    def muscle_torque(self, angle_deg, activations) -> np.ndarray:
        """Muscle knee torque (N·m, extension positive); activations ``(..., 7)``."""
        a = np.asarray(activations, dtype=float)
        angle = np.asarray(angle_deg, dtype=float)
        return np.sum(a * self.weights(angle), axis=-1)

    def gravity_moment(self, angle_deg) -> np.ndarray:
        """Gravity moment of the shank and foot about the knee (N·m, extension positive)."""
        return -self.weight_moment_nm * np.cos(np.radians(np.asarray(angle_deg, dtype=float)))

    def release(self, start_angle_deg: float, activations, counter_torque_nm: float, *, duration_s: float = 4.0) -> float:
        """Final knee angle (deg) of a forward simulation with the knee free.

        ``I * phi'' = -(muscle + gravity - counter) - b * phi'`` (phi the flexion in radians; an
        extension torque reduces flexion), with stiff stops at the range ends, integrated by
        :func:`scipy.integrate.solve_ivp` for ``duration_s`` seconds.
        """
        from scipy.integrate import solve_ivp

        a = np.asarray(activations, dtype=float)
        lo, hi = np.radians(self.angle_range_deg)
        stop_stiffness = 5e4  # N·m/rad

        def rhs(_t, y):
            phi, omega = y
            angle = np.degrees(phi)
            net = float(self.muscle_torque(angle, a)) + float(self.gravity_moment(angle)) - counter_torque_nm
            stop = -stop_stiffness * (phi - hi) if phi > hi else (stop_stiffness * (lo - phi) if phi < lo else 0.0)
            stop_damping = -40.0 * omega if (phi > hi or phi < lo) else 0.0
            return [omega, (-net - self.damping_nms_per_rad * omega + stop + stop_damping) / self.inertia_kgm2]

        solution = solve_ivp(rhs, (0.0, duration_s), [np.radians(start_angle_deg), 0.0], method="LSODA", rtol=1e-8, atol=1e-10)
        return float(np.clip(np.degrees(solution.y[0, -1]), *self.angle_range_deg))
