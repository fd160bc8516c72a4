"""A fast vectorised static knee-torque evaluator for the activation search.

:class:`TorqueSurface` asks OpenSim once for each knee muscle's muscle-tendon length and knee
moment arm over the knee's range (a fine angle grid), and for the gravity moment, then solves the
Thelen (2003) muscle-tendon equilibrium at zero fibre velocity in numpy for any batch of
activations: the same curves and equilibrium as OpenSim's ``Thelen2003Muscle`` (OpenSim 4:
Gaussian active force-length, exponential passive force-length, exponential-linear tendon with
``eToe = 99 e0 e^3 / (166 e^3 - 67)``, fixed-width pennation, minimum activation 0.01). Tests hold
it to :func:`synergysim.protocol.isometric_knee_torque`.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from synergysim.errors import InputError
from synergysim.model._opensim import opensim_module
from synergysim.recording import CANONICAL_MUSCLES


class _ThelenParameters:
    """Per-muscle Thelen2003 parameters as arrays of shape (n_muscles,)."""

    def __init__(self, muscles):
        osim = opensim_module()
        rows = []
        for muscle in muscles:
            thelen = osim.Thelen2003Muscle.safeDownCast(muscle)
            if thelen is None:
                raise InputError(
                    muscle.getName(),
                    f"the fast evaluator models Thelen2003Muscle only, this muscle is a "
                    f"{muscle.getConcreteClassName()}; use isometric_knee_torque",
                )
            rows.append((
                thelen.getMaxIsometricForce(), thelen.getOptimalFiberLength(), thelen.getTendonSlackLength(),
                thelen.getPennationAngleAtOptimalFiberLength(), thelen.get_FmaxTendonStrain(),
                thelen.get_FmaxMuscleStrain(), thelen.get_KshapeActive(), thelen.get_KshapePassive(),
                thelen.get_minimum_activation(), thelen.get_maximum_pennation_angle(),
            ))
        values = np.array(rows, dtype=float).reshape(-1, 10)
        (self.fmax, self.lopt, self.lts, self.penn, self.e0_tendon, self.e0_muscle, self.k_active,
         self.k_passive, self.min_activation, self.max_pennation) = values.T
        self.height = self.lopt * np.sin(self.penn)  # parallelogram height, fixed-width pennation
        self.min_fibre = np.maximum(self.height / np.sin(self.max_pennation), 1e-3 * self.lopt)
        e3 = math.exp(3.0)
        self.e_toe = 99.0 * self.e0_tendon * e3 / (166.0 * e3 - 67.0)
        self.k_lin = 0.67 / (self.e0_tendon - self.e_toe)


def _tendon(strain, p):
    """Thelen2003 normalised tendon force and its derivative w.r.t. normalised tendon length."""
    k_toe, f_toe = 3.0, 0.33
    toe_scale = f_toe / (math.exp(k_toe) - 1.0)
    positive = np.maximum(strain, 0.0)
    in_toe = strain <= p.e_toe
    x = np.minimum(positive, p.e_toe) * (k_toe / p.e_toe)
    exp_toe = np.exp(x)
    force = np.where(in_toe, toe_scale * (exp_toe - 1.0), p.k_lin * (strain - p.e_toe) + f_toe)
    slope = np.where(in_toe, toe_scale * (k_toe / p.e_toe) * exp_toe, p.k_lin)
    slack = strain <= 0.0
    return np.where(slack, 0.0, force), np.where(slack, 0.0, slope)


def _fibre(norm_length, p):
    """Active (Gaussian) and passive (exponential) force-length multipliers and derivatives."""
    d = norm_length - 1.0
    active = np.exp(-d * d / p.k_active)
    d_active = -2.0 * d / p.k_active * active
    stretched = d > 0.0
    scale = 1.0 / (np.exp(p.k_passive) - 1.0)
    e = np.exp(p.k_passive * np.maximum(d, 0.0) / p.e0_muscle)
    passive = np.where(stretched, (e - 1.0) * scale, 0.0)
    d_passive = np.where(stretched, p.k_passive / p.e0_muscle * e * scale, 0.0)
    return active, d_active, passive, d_passive


def solve_thelen_equilibrium(mt_length, activation, p, *, tolerance=1e-10, max_iterations=100):
    """Fibre length and tendon force of Thelen2003 muscles in static equilibrium.

    Solves (a f_L(l) + f_PE(l)) cos(phi) = f_T(L_T) with L_T = L_MT - l cos(phi) and
    l sin(phi) = l_opt sin(phi_opt), by Newton steps kept inside a bracket (bisection fallback);
    only unconverged elements are iterated.

    Parameters
    ----------
    mt_length : ndarray, shape (..., n_muscles)
        Muscle-tendon lengths, m.
    activation : ndarray, shape (..., n_muscles)
        Activations (clamped below at the muscle's minimum activation, as OpenSim does).
    p : _ThelenParameters
    tolerance : float
        On the force residual normalised by the maximal isometric force (OpenSim: 1e-8).

    Returns
    -------
    fibre_length_m, tendon_force_n : ndarray, shape (..., n_muscles)
    """
    mt_length, activation = np.broadcast_arrays(np.asarray(mt_length, float), np.asarray(activation, float))
    shape = mt_length.shape
    n_muscles = shape[-1] if mt_length.ndim else 1
    flat_length = mt_length.reshape(-1)
    column = np.tile(np.arange(n_muscles), flat_length.size // max(n_muscles, 1))
    a_all = np.clip(activation.reshape(-1), p.min_activation[column], 1.0)
    h2_all = p.height[column] ** 2
    low_all = p.min_fibre[column].copy()
    along_slack = np.maximum(flat_length - p.lts[column], 0.0)  # fibre length along tendon at tendon slack
    high_all = np.maximum(np.sqrt(along_slack ** 2 + h2_all), low_all * (1 + 1e-12))
    # first guess: tendon stretched in proportion to activation (about e0 at full force)
    along = np.maximum(flat_length - p.lts[column] * (1.0 + p.e0_tendon[column] * a_all), 0.0)
    x_all = np.clip(np.sqrt(along ** 2 + h2_all), low_all, high_all)
    todo = np.arange(flat_length.size)
    for _ in range(max_iterations):
        if todo.size == 0:
            break
        c = column[todo]
        q = _Subset(p, c)
        x, low, high, a, h2, length = x_all[todo], low_all[todo], high_all[todo], a_all[todo], h2_all[todo], flat_length[todo]
        along = np.sqrt(np.maximum(x * x - h2, 1e-300))
        cos_phi = along / x
        active, d_active, passive, d_passive = _fibre(x / q.lopt, q)
        f_tendon, d_tendon = _tendon((length - along) / q.lts - 1.0, q)
        fibre_force = a * active + passive
        residual = fibre_force * cos_phi - f_tendon
        done = (np.abs(residual) < tolerance) | (high - low < 1e-15)
        d_cos = h2 / (x ** 3 * cos_phi)
        derivative = (a * d_active + d_passive) / q.lopt * cos_phi + fibre_force * d_cos + d_tendon / (q.lts * cos_phi)
        negative = residual < 0.0
        low = np.where(negative, x, low)
        high = np.where(negative, high, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = x - residual / derivative
        inside = np.isfinite(step) & (step > low) & (step < high)
        x_new = np.where(inside, step, 0.5 * (low + high))
        x_all[todo] = np.where(done, x, x_new)
        low_all[todo] = low
        high_all[todo] = high
        todo = todo[~done]
    c = column
    along = np.sqrt(np.maximum(x_all * x_all - h2_all, 0.0))
    f_tendon, _ = _tendon((flat_length - along) / p.lts[c] - 1.0, _Subset(p, c))
    return x_all.reshape(shape), (f_tendon * p.fmax[c]).reshape(shape)


class _Subset:
    """The parameters of the muscles in ``columns`` (one entry per element being solved)."""

    _FIELDS = ("lopt", "lts", "e0_muscle", "k_active", "k_passive", "e_toe", "k_lin")

    def __init__(self, p, columns):
        for name in self._FIELDS:
            setattr(self, name, getattr(p, name)[columns])


class TorqueSurface:
    """Static knee torque for batches of activations, fast (numpy), held to OpenSim by tests.

    Parameters
    ----------
    model : KneeModel
    step_deg : float, default=0.25
        Angle step of the OpenSim tables of muscle-tendon length and moment arm (linear
        interpolation between the steps).

    Notes
    -----
    Activations are arrays whose last axis is the 7 canonical muscles in ``CANONICAL_MUSCLES``
    order (RF VL VM ST BF MG TA); muscles the model lacks are ignored. Non-canonical knee muscles
    of a user model act passively (activation 0). Angles are knee flexion in degrees; torques N·m,
    extension positive; the gravity moment is not part of the muscle torque.

    Examples
    --------
    >>> import numpy as np
    >>> from synergysim.model import build_knee_model
    >>> surface = TorqueSurface(build_knee_model())
    >>> torques = surface.muscle_torque(60.0, np.array([[1, 1, 1, 0, 0, 0, 0], [0, 0, 0, 1, 1, 0, 0]]))
    >>> bool(torques[0] > 100 and torques[1] < 0)
    True
    """

    muscles = CANONICAL_MUSCLES

    def __init__(self, model, *, step_deg: float = 0.25, activation_step: float | None = 0.02):
        if activation_step is not None and not (isinstance(activation_step, (int, float)) and 0.001 <= activation_step <= 0.25):
            raise InputError("activation_step", f"expected a step between 0.001 and 0.25 or None, got {activation_step!r}")
        if not (isinstance(step_deg, (int, float)) and 0.01 <= step_deg <= 5.0):
            raise InputError("step_deg", f"expected a step between 0.01 and 5 degrees, got {step_deg!r}")
        osim = opensim_module()
        self.model = model
        self.angle_range_deg = model.angle_range_deg
        low, high = self.angle_range_deg
        count = int(math.ceil((high - low) / step_deg)) + 1
        self.angles_deg = np.linspace(low, high, count)
        osim_model = model.osim_model
        muscle_set = osim_model.getMuscles()
        knee_names = list(model.knee_muscles())
        canonical_of = {name: m for m, name in model.muscle_names.items()}
        # order: canonical muscles first (CANONICAL_MUSCLES order), then the others
        ordered = [model.muscle_names[m] for m in model.muscles]
        ordered += [n for n in knee_names if n not in canonical_of]
        self._names = ordered
        self._column = np.array(
            [CANONICAL_MUSCLES.index(canonical_of[n]) if n in canonical_of else -1 for n in ordered], dtype=int
        )
        muscles = [muscle_set.get(name) for name in ordered]
        self._params = _ThelenParameters(muscles)
        state = osim.State(model.state)
        coordinate = model.knee()
        lengths = np.empty((count, len(muscles)))
        arms = np.empty((count, len(muscles)))
        for i, angle in enumerate(self.angles_deg):
            model.set_knee_angle(state, angle)
            osim_model.realizePosition(state)
            for j, muscle in enumerate(muscles):
                lengths[i, j] = muscle.getLength(state)
                arms[i, j] = muscle.computeMomentArm(state, coordinate)
        self._lengths = lengths
        self._arms = -model.flexion_sign * arms  # extension positive
        from synergysim.protocol.gravity import gravity_moment

        coarse = self.angles_deg[:: max(1, int(round(1.0 / step_deg)))]
        if coarse[-1] != self.angles_deg[-1]:
            coarse = np.append(coarse, self.angles_deg[-1])
        self._gravity_angles = coarse
        self._gravity = np.array([gravity_moment(model, a) for a in coarse])
        self.activation_step = activation_step
        if activation_step is not None:
            # tendon force over (angle grid, activation grid) for fast single evaluations
            # levels from each muscle's minimum activation (OpenSim clamps below it) to 1
            n_levels = int(round(1.0 / activation_step)) + 1
            fraction = np.linspace(0.0, 1.0, n_levels)
            self._levels = fraction
            lengths_grid = np.broadcast_to(lengths[:, None, :], (count, n_levels, len(muscles)))
            amin = self._params.min_activation
            act_grid = np.broadcast_to(amin + fraction[:, None] * (1.0 - amin), lengths_grid.shape)
            self._force_table = solve_thelen_equilibrium(lengths_grid, act_grid, self._params)[1]

    # --- inputs ---------------------------------------------------------------------------------
    def _angles(self, angle_deg):
        angle = np.asarray(angle_deg, dtype=float)
        low, high = self.angle_range_deg
        if angle.size and (not np.all(np.isfinite(angle)) or angle.min() < low - 1e-9 or angle.max() > high + 1e-9):
            raise InputError("angle_deg", f"knee flexion angle outside the model's range {low:g} to {high:g} deg")
        return angle

    def _activations(self, activations):
        if isinstance(activations, Mapping):
            values = self.model.check_activations(activations)
            activations = np.array([values.get(m, 0.0) for m in CANONICAL_MUSCLES])
        act = np.asarray(activations, dtype=float)
        if act.ndim == 0 or act.shape[-1] != len(CANONICAL_MUSCLES):
            raise InputError("activations", f"expected an array whose last axis has the 7 muscles "
                                            f"{', '.join(CANONICAL_MUSCLES)}, got shape {act.shape}")
        if act.size and (not np.all(np.isfinite(act)) or act.min() < 0.0 or act.max() > 1.0):
            raise InputError("activations", "activations must lie in [0, 1]")
        return act

    def _table(self, table, angle):
        return np.stack([np.interp(angle, self.angles_deg, table[:, j]) for j in range(table.shape[1])], axis=-1)

    # --- outputs --------------------------------------------------------------------------------
    def moment_arms(self, angle_deg) -> np.ndarray:
        """Knee moment arms, m, extension positive, shape (..., 7) in CANONICAL_MUSCLES order."""
        angle = self._angles(angle_deg)
        arms = self._table(self._arms, angle)
        out = np.zeros(angle.shape + (len(CANONICAL_MUSCLES),))
        canonical = self._column >= 0
        out[..., self._column[canonical]] = arms[..., canonical]
        return out

    def evaluate(self, angle_deg, activations) -> dict:
        """Everything at once: per-muscle arrays of shape (..., 7) and the total.

        Returns a dict with ``moment_arm_m``, ``tendon_force_n``, ``fibre_length_m``, ``torque_nm``
        (per canonical muscle), ``other_muscles_nm`` and ``muscle_torque_nm`` (the sum, N·m).
        """
        angle = self._angles(angle_deg)
        act = self._activations(activations)
        shape = np.broadcast_shapes(angle.shape, act.shape[:-1])
        angle = np.broadcast_to(angle, shape)
        act = np.broadcast_to(act, shape + (len(CANONICAL_MUSCLES),))
        lengths = self._table(self._lengths, angle)
        arms = self._table(self._arms, angle)
        muscle_act = np.zeros(shape + (len(self._names),))
        canonical = self._column >= 0
        muscle_act[..., canonical] = act[..., self._column[canonical]]
        fibre, force = solve_thelen_equilibrium(lengths, muscle_act, self._params)
        torque = arms * force
        result = {}
        for key, values in (("moment_arm_m", arms), ("tendon_force_n", force), ("fibre_length_m", fibre),
                            ("torque_nm", torque)):
            out = np.zeros(shape + (len(CANONICAL_MUSCLES),))
            out[..., self._column[canonical]] = values[..., canonical]
            result[key] = out
        result["other_muscles_nm"] = torque[..., ~canonical].sum(axis=-1)
        result["muscle_torque_nm"] = torque.sum(axis=-1)
        return result

    def muscle_torque(self, angle_deg, activations) -> np.ndarray:
        """Knee torque of the muscles, N·m, extension positive; shape = broadcast of
        ``angle_deg`` and ``activations[..., 0]``.

        With ``activation_step`` set (default) the tendon forces come from a table over the angle
        grid x activation grid (bilinear interpolation of the exact numpy equilibrium), else the
        equilibrium is solved for each call (:meth:`evaluate`).
        """
        if self.activation_step is None:
            return self.evaluate(angle_deg, activations)["muscle_torque_nm"]
        angle = self._angles(angle_deg)
        act = self._activations(activations)
        shape = np.broadcast_shapes(angle.shape, act.shape[:-1])
        # position on the angle grid
        step = self.angles_deg[1] - self.angles_deg[0]
        u = np.clip((np.broadcast_to(angle, shape) - self.angles_deg[0]) / step, 0.0, len(self.angles_deg) - 1.000001)
        i = u.astype(int)
        du = (u - i)[..., None]
        muscle_act = np.zeros(shape + (len(self._names),))
        canonical = self._column >= 0
        muscle_act[..., canonical] = np.broadcast_to(act, shape + (len(CANONICAL_MUSCLES),))[..., self._column[canonical]]
        amin = self._params.min_activation
        v = np.clip((muscle_act - amin) / (1.0 - amin) * (len(self._levels) - 1), 0.0, len(self._levels) - 1.000001)
        k = v.astype(int)
        dv = v - k
        columns = np.arange(len(self._names))
        table = self._force_table
        i0 = i[..., None]
        f00 = table[i0, k, columns]
        f01 = table[i0, k + 1, columns]
        f10 = table[i0 + 1, k, columns]
        f11 = table[i0 + 1, k + 1, columns]
        force = (1 - du) * ((1 - dv) * f00 + dv * f01) + du * ((1 - dv) * f10 + dv * f11)
        arms = (1 - du) * self._arms[i] + du * self._arms[np.minimum(i + 1, len(self.angles_deg) - 1)]
        return (arms * force).sum(axis=-1)

    def gravity_moment(self, angle_deg) -> np.ndarray:
        """Gravity moment of shank and foot, N·m, extension positive (interpolated, 1 deg table)."""
        angle = self._angles(angle_deg)
        from scipy.interpolate import CubicSpline

        if not hasattr(self, "_gravity_spline"):
            self._gravity_spline = CubicSpline(self._gravity_angles, self._gravity)
        return self._gravity_spline(angle)

    def max_torques(self, angle_deg) -> dict:
        """Maximal isometric torque of the extensors (RF VL VM at 1) and flexors (ST BF MG at 1), N·m."""
        ext = np.array([1, 1, 1, 0, 0, 0, 0], float)
        flex = np.array([0, 0, 0, 1, 1, 1, 0], float)
        return {"extensors_nm": self.muscle_torque(angle_deg, ext), "flexors_nm": self.muscle_torque(angle_deg, flex)}

    def __getstate__(self):
        data = self.__dict__.copy()
        data.pop("_gravity_spline", None)
        return data
