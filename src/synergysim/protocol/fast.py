"""A fast vectorised static knee-torque evaluator for the activation search.

:class:`TorqueSurface` asks the model once for each knee muscle's muscle-tendon length and knee
moment arm over the knee's range (a fine angle grid), and for the gravity moment. Thelen2003
muscles are then solved in numpy (the Thelen (2003) muscle-tendon equilibrium at zero fibre
velocity) for any batch of activations; muscles of other classes (Millard2012,
DeGrooteFregly2016) are tabled from OpenSim's own equilibrium. The numpy Thelen solver uses the same curves and equilibrium as OpenSim's ``Thelen2003Muscle`` (OpenSim 4:
Gaussian active force-length, exponential passive force-length, exponential-linear tendon with
``eToe = 99 e0 e^3 / (166 e^3 - 67)``, fixed-width pennation, minimum activation 0.01). Tests hold
it to :func:`synergysim.protocol.isometric_knee_torque`.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from synergysim.errors import InputError
from synergysim.model import check_activation_array, check_number

#: Muscle classes the fast evaluator tables from OpenSim's own equilibrium (Thelen2003Muscle is
#: solved in numpy).
OPENSIM_TABLED_CLASSES = ("Millard2012EquilibriumMuscle", "Millard2012AccelerationMuscle",
                          "DeGrooteFregly2016Muscle", "RigidTendonMuscle")


class ThelenParameters:
    """Per-muscle Thelen2003 parameters as arrays of shape (n_muscles,), with the derived quantities
    the equilibrium solver uses, from rows of :meth:`synergysim.model.JointModel.thelen_parameters`
    (Fmax N, optimal fibre length m, tendon slack length m, pennation at optimal length rad,
    tendon strain at Fmax, muscle strain at Fmax, active and passive shape factors, minimum
    activation, maximum pennation rad).

    Derived as in OpenSim's ``Thelen2003Muscle`` (Thelen 2003): the fixed parallelogram height
    ``lopt sin(penn)``, the shortest fibre (at the maximum pennation), the toe strain
    ``eToe = 99 e0 e^3 / (166 e^3 - 67)`` and the linear tendon stiffness ``0.67 / (e0 - eToe)``.
    The one copy of these constants: the fast evaluator and the calibration both use it.
    """

    def __init__(self, rows):
        values = np.asarray(rows, dtype=float).reshape(-1, 10)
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
    p : ThelenParameters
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
    activation_step : float or None, default=0.02
        Activation step of the tendon-force table :meth:`muscle_torque` interpolates; None solves
        the equilibrium at every call (Thelen2003 muscles only; other classes always use the table).

    Notes
    -----
    Activations are arrays whose last axis is the task's channels (``model.channels``; the knee:
    RF VL VM ST BF MG TA); the model's muscle map carries them to its muscles (a lumped vasti
    muscle gets mean(VL, VM)). Undriven muscles crossing the joint act passively (activation 0).

    Thelen2003 muscles are solved in numpy (the same curves and equilibrium as OpenSim's
    ``Thelen2003Muscle``). Every other muscle class (Millard2012, DeGrooteFregly2016) is tabled
    from OpenSim's own static equilibrium (``Muscle.computeEquilibrium``) over the angle grid x
    activation grid and interpolated bilinearly.

    Angles are degrees in the task's convention (the knee: flexion); torques N·m, positive in
    the task's direction (the knee: extension); the gravity moment is not part of the muscle torque.

    Examples
    --------
    >>> import numpy as np
    >>> from synergysim.model import build_knee_model
    >>> surface = TorqueSurface(build_knee_model())
    >>> torques = surface.muscle_torque(60.0, np.array([[1, 1, 1, 0, 0, 0, 0], [0, 0, 0, 1, 1, 0, 0]]))
    >>> bool(torques[0] > 100 and torques[1] < 0)
    True
    """

    def __init__(self, model, *, step_deg: float = 0.25, activation_step: float | None = 0.02):
        if activation_step is not None:
            activation_step = check_number(activation_step, name="activation_step", low=0.001, high=0.25, unit="")
        step_deg = check_number(step_deg, name="step_deg", low=0.01, high=5.0)
        self.model = model
        self.muscles = self.channels = tuple(model.channels)
        self.angle_range_deg = model.angle_range_deg
        low, high = self.angle_range_deg
        count = int(math.ceil((high - low) / step_deg)) + 1
        self.angles_deg = np.linspace(low, high, count)
        # columns: each channel's own muscle (channel order), then other driven muscles, then the
        # undriven knee muscles (passive)
        own = [model.own_muscles[m] for m in model.muscles if m in model.own_muscles]
        driven = [n for n in model.torque_muscles() if n in model.muscle_map.rules and n not in own]
        passive = [n for n in model.torque_muscles() if n not in model.muscle_map.rules]
        self._names = own + driven + passive
        self._own = len(own)
        self._weights = model.activation_matrix(self._names)  # (n_names, n_channels)
        self._own_channel = np.array([self.channels.index(m) for m in model.muscles if m in model.own_muscles],
                                     dtype=int)
        classes = [model.muscle_classes[n] for n in self._names]
        self._thelen = np.array([c == "Thelen2003Muscle" for c in classes])
        self._params = ThelenParameters(model.thelen_parameters([n for n, t in zip(self._names, self._thelen) if t]))
        lengths, arms = model.path_tables(self.angles_deg, self._names)
        self._lengths = lengths
        self._arms = arms  # extension positive
        coarse = self.angles_deg[:: max(1, int(round(1.0 / step_deg)))]
        if coarse[-1] != self.angles_deg[-1]:
            coarse = np.append(coarse, self.angles_deg[-1])
        self._gravity_angles = coarse
        self._gravity = np.array([model.gravity_moment(a) for a in coarse])
        self._minimum = np.array([model.minimum_activation(n) for n in self._names])
        self.activation_step = activation_step
        n_levels = int(round(1.0 / (activation_step or 0.02))) + 1
        self._levels = np.linspace(0.0, 1.0, n_levels)
        # tendon force (and fibre length) over (angle grid, activation grid, muscle), levels from
        # each muscle's minimum activation (OpenSim clamps below it) to 1
        amin = self._minimum
        act_grid = amin + self._levels[:, None] * (1.0 - amin)  # (n_levels, n_names)
        self._force_table = np.empty((count, n_levels, len(self._names)))
        self._fibre_table = np.full_like(self._force_table, np.nan)
        if self._thelen.any():
            shape = (count, n_levels, int(self._thelen.sum()))
            lengths_grid = np.broadcast_to(lengths[:, None, self._thelen], shape)
            fibre, force = solve_thelen_equilibrium(lengths_grid, np.broadcast_to(act_grid[:, self._thelen], shape),
                                                    self._params)
            self._force_table[..., self._thelen] = force
            self._fibre_table[..., self._thelen] = fibre
        if (~self._thelen).any():
            others = [n for n, t in zip(self._names, self._thelen) if not t]
            unsupported = [n for n in others if model.muscle_classes[n] not in OPENSIM_TABLED_CLASSES]
            if unsupported:
                name = unsupported[0]
                raise InputError(name, f"the fast evaluator handles {', '.join(('Thelen2003Muscle',) + OPENSIM_TABLED_CLASSES)}; "
                                       f"this muscle is a {model.muscle_classes[name]}")
            # OpenSim's equilibrium on every other angle and level (a quarter of the calls),
            # interpolated linearly onto the fine grid (tests hold it to OpenSim within 0.5 %)
            rows = _every_other(count)
            levels = _every_other(n_levels)
            force, fibre = model.equilibrium_force_table(self.angles_deg[rows], act_grid[levels][:, ~self._thelen], others)
            self._force_table[..., ~self._thelen] = _refine(force, rows, levels, count, n_levels)
            self._fibre_table[..., ~self._thelen] = _refine(fibre, rows, levels, count, n_levels)

    # --- inputs ---------------------------------------------------------------------------------
    def _model_activations(self, activations):
        """Channel activations (..., n_channels) or a mapping -> model-muscle activations (..., n_names)."""
        if isinstance(activations, Mapping):
            activations = self.model.activation_vector(activations)
        act = check_activation_array(activations, channels=self.channels)
        return act, act @ self._weights.T

    def _table(self, table, angle):
        return np.stack([np.interp(angle, self.angles_deg, table[:, j]) for j in range(table.shape[1])], axis=-1)

    def _angle_cells(self, angle):
        """The angle half of the table interpolation: each angle's grid cell ``i`` (its lower
        grid angle) and its fraction ``du`` (..., 1) of the way to the next."""
        step = self.angles_deg[1] - self.angles_deg[0]
        # clipped by maximum and minimum (np.clip's values here: the angles are inside the range,
        # never -0.0 from the subtraction; np.clip costs more per call)
        u = np.minimum(np.maximum((angle - self.angles_deg[0]) / step, 0.0), len(self.angles_deg) - 1.000001)
        i = u.astype(int)
        return i, (u - i)[..., None]

    def _activation_cells(self, muscle_act):
        """The activation half: each model muscle's level cell ``k`` and fraction ``dv`` (from
        its minimum activation, below which OpenSim clamps, to 1)."""
        amin = self._minimum
        v = np.clip((muscle_act - amin) / (1.0 - amin) * (len(self._levels) - 1), 0.0, len(self._levels) - 1.000001)
        k = v.astype(int)
        return k, v - k

    def _interpolate(self, i, du, k, dv, *, fibre=True):
        """Bilinear interpolation of the force (and, with ``fibre``, fibre-length) tables in the
        cells of :meth:`_angle_cells` and :meth:`_activation_cells`, and the moment arms at the
        angles; the fibre length is None without ``fibre``."""
        n_levels, n_names = self._force_table.shape[1:]
        # flat indices of the lower corners in the (angle, level, muscle) tables
        corner = (i[..., None] * n_levels + k) * n_names + np.arange(n_names)
        out = [None, None]
        for slot, table in enumerate((self._force_table, self._fibre_table) if fibre else (self._force_table,)):
            out[slot] = _blend(1 - du, du, 1 - dv, dv, *_corners(table, corner))
        arms = self._arm_at(i, du)
        return out[0], out[1], arms

    def _arm_at(self, i, du):
        """Moment arms (..., n_names) in the angle cells ``i``, ``du`` (linear interpolation)."""
        return (1 - du) * self._arms[i] + du * self._arms[np.minimum(i + 1, len(self.angles_deg) - 1)]

    def _on_grid(self, angle, muscle_act, *, fibre=True):
        """Bilinear interpolation of the force (and, with ``fibre``, fibre-length) tables at
        (angle, model activations); the fibre length is None without ``fibre``."""
        i, du = self._angle_cells(angle)
        k, dv = self._activation_cells(muscle_act)
        return self._interpolate(i, du, k, dv, fibre=fibre)

    # --- outputs --------------------------------------------------------------------------------
    @property
    def model_muscles(self) -> tuple[str, ...]:
        """The model muscles whose torque is summed, in the order of ``model_*`` arrays."""
        return tuple(self._names)

    def moment_arms(self, angle_deg) -> np.ndarray:
        """Moment arms of each channel's own muscle, m, task-positive, shape (..., n_channels)
        (0 for a channel without a muscle of its own, e.g. VL and VM of a lumped vasti)."""
        angle = self.model.check_angle(angle_deg)
        arms = self._table(self._arms, np.asarray(angle))
        out = np.zeros(np.shape(angle) + (len(self.channels),))
        out[..., self._own_channel] = arms[..., : self._own]
        return out

    def evaluate(self, angle_deg, activations) -> dict:
        """Everything at once: per-channel arrays of shape (..., n_channels) and the total.

        Returns a dict with ``moment_arm_m``, ``tendon_force_n``, ``fibre_length_m``, ``torque_nm``
        (of each channel's own muscle, :attr:`KneeModel.own_muscles`; 0 for a channel without
        one), ``model_torque_nm`` (..., n_model_muscles, in
        :attr:`model_muscles` order), ``other_muscles_nm`` (the rest: other driven and passive
        knee muscles) and ``muscle_torque_nm`` (the sum, N·m). Thelen2003 muscles are solved
        exactly; other classes come from the OpenSim table.
        """
        angle = np.asarray(self.model.check_angle(angle_deg))
        act, muscle_act = self._model_activations(activations)
        shape = np.broadcast_shapes(angle.shape, act.shape[:-1])
        angle = np.broadcast_to(angle, shape)
        muscle_act = np.broadcast_to(muscle_act, shape + (len(self._names),))
        lengths = self._table(self._lengths, angle)
        arms = self._table(self._arms, angle)
        if (~self._thelen).any():  # tabled classes from the OpenSim table; Thelen columns solved below
            force, fibre, _ = self._on_grid(angle, muscle_act)
        else:
            force = np.empty(shape + (len(self._names),))
            fibre = np.empty_like(force)
        if self._thelen.any():
            exact_fibre, exact_force = solve_thelen_equilibrium(lengths[..., self._thelen],
                                                                muscle_act[..., self._thelen], self._params)
            force[..., self._thelen] = exact_force
            fibre[..., self._thelen] = exact_fibre
        torque = arms * force
        result = {}
        for key, values in (("moment_arm_m", arms), ("tendon_force_n", force), ("fibre_length_m", fibre),
                            ("torque_nm", torque)):
            out = np.zeros(shape + (len(self.channels),))
            out[..., self._own_channel] = values[..., : self._own]
            result[key] = out
        result["model_torque_nm"] = torque
        result["other_muscles_nm"] = torque[..., self._own:].sum(axis=-1)
        result["muscle_torque_nm"] = torque.sum(axis=-1)
        return result

    def muscle_torque(self, angle_deg, activations) -> np.ndarray:
        """Joint torque of the muscles, N·m, task-positive (knee: extension); shape = broadcast of
        ``angle_deg`` and ``activations[..., 0]``.

        With ``activation_step`` set (default) the tendon forces come from a table over the angle
        grid x activation grid (bilinear interpolation), else the equilibrium is solved for each
        call (:meth:`evaluate`).
        """
        if self.activation_step is None:
            return self.evaluate(angle_deg, activations)["muscle_torque_nm"]
        angle = np.asarray(self.model.check_angle(angle_deg))
        act, muscle_act = self._model_activations(activations)
        shape = np.broadcast_shapes(angle.shape, act.shape[:-1])
        muscle_act = np.broadcast_to(muscle_act, shape + (len(self._names),))
        force, _, arms = self._on_grid(np.broadcast_to(angle, shape), muscle_act, fibre=False)
        return (arms * force).sum(axis=-1)

    def pattern_torques(self, activations, *, grid_deg=None, compiled: bool = True) -> "PatternTorques | None":
        """The muscle torque of fixed patterns at any angles and at the angles of ``grid_deg``
        (:class:`PatternTorques`): what :meth:`muscle_torque` gives, bit for bit, with each
        pattern's activation cells found once (``compiled``: in the compiled loops of
        ``synergysim.protocol._kernels``, else in numpy). None without the activation table
        (``activation_step=None``: every call solves the equilibrium)."""
        if self.activation_step is None:
            return None
        return PatternTorques(self, activations, grid_deg=grid_deg, compiled=compiled)

    def gravity_moment(self, angle_deg) -> np.ndarray:
        """Gravity moment about the joint, N·m, task-positive (interpolated, 1 deg table)."""
        angle = self.model.check_angle(angle_deg)
        return self.gravity_spline()(angle)

    def gravity_spline(self):
        """The cubic spline (``scipy.interpolate.CubicSpline`` of the 1 deg table) that
        :meth:`gravity_moment` evaluates."""
        if not hasattr(self, "_gravity_spline"):
            from scipy.interpolate import CubicSpline

            self._gravity_spline = CubicSpline(self._gravity_angles, self._gravity)
        return self._gravity_spline

    def max_torques(self, angle_deg) -> dict:
        """Maximal isometric torque of the task's agonists and of its antagonists at 1, N·m
        (the knee: ``extensors_nm`` RF VL VM, ``flexors_nm`` ST BF MG; see :func:`agonist_sets`)."""
        from synergysim.task import agonist_sets

        agonists, antagonists = agonist_sets(self.model.task)
        on = np.array([1.0 if c in agonists else 0.0 for c in self.channels])
        off = np.array([1.0 if c in antagonists else 0.0 for c in self.channels])
        names = ("extensors_nm", "flexors_nm") if self.model.task.is_knee else ("agonists_nm", "antagonists_nm")
        return {names[0]: self.muscle_torque(angle_deg, on), names[1]: self.muscle_torque(angle_deg, off)}

    def _grid_tables(self, grid_deg, block: int):
        """What :class:`PatternTorques` needs of an angle grid, made once per grid and cached:
        each angle's cell (flat offset, 1 - du, du) and moment arms, and per block of ``block``
        consecutive angles the least and largest tendon force of every (activation cell,
        muscle) and the least and largest moment arm of every muscle over the block's angles
        (the bounds of :meth:`PatternTorques.grid_bounds`; None when a tendon force is negative
        or not finite, where they would not bound the torque)."""
        key = (np.asarray(grid_deg, dtype=float).tobytes(), int(block))
        cache = self.__dict__.setdefault("_grid_cache", {})
        if key not in cache:
            grid = np.asarray(self.model.check_angle(np.asarray(grid_deg, dtype=float), name="grid_deg"))
            n_levels, n_names = self._force_table.shape[1:]
            i, du = self._angle_cells(grid)
            arms = self._arm_at(i, du)
            cells = (i * (n_levels * n_names), 1 - du, du, arms)
            bounds = None
            table = self._force_table
            if np.isfinite(table).all() and table.min() >= 0.0:
                low, high, arm_low, arm_high = [], [], [], []
                for start in range(0, grid.size, block):
                    rows = np.unique(np.concatenate([i[start:start + block], i[start:start + block] + 1]))
                    least, most = table[rows].min(axis=0), table[rows].max(axis=0)  # (n_levels, n_names)
                    low.append(np.minimum(least[:-1], least[1:]))  # over the cell's two levels
                    high.append(np.maximum(most[:-1], most[1:]))
                    arm_low.append(arms[start:start + block].min(axis=0))
                    arm_high.append(arms[start:start + block].max(axis=0))
                least, most, arm_low, arm_high = (np.stack(v) for v in (low, high, arm_low, arm_high))
                arm_low, arm_high = arm_low[:, None, :], arm_high[:, None, :]  # (n_blocks, 1, n_names)
                # each muscle's torque bounds per (block, activation cell): with a force >= 0 the
                # arm's sign picks the force's end; one row per (muscle, cell), the lower bounds of
                # the blocks then the upper ones, for one gather of a pattern's rows
                lower = np.where(arm_low < 0, arm_low * most, arm_low * least).transpose(2, 1, 0)
                upper = np.where(arm_high < 0, arm_high * least, arm_high * most).transpose(2, 1, 0)
                largest = (np.maximum(np.abs(arm_low), np.abs(arm_high)) * most).max(axis=1).sum(axis=-1)
                rows = np.concatenate([lower, upper], axis=-1).reshape(n_names * (n_levels - 1), -1)
                bounds = (np.ascontiguousarray(rows), 1e-9 * largest)
            cache[key] = (cells, bounds)
        return cache[key]

    def _kernel_tables(self):
        """``(force, arms, angle0_deg, step_deg)``: the tendon-force table flattened and the moment
        arms as the compiled loops read them (C-contiguous and writable: numba compiles a loop
        again for a read-only array, e.g. one Dask handed over), the table's first angle and
        step; made once."""
        if "_kernel_cache" not in self.__dict__:
            angles = self.angles_deg
            self._kernel_cache = (_for_kernels(self._force_table.reshape(-1), float), _for_kernels(self._arms, float),
                                  float(angles[0]), float(angles[1] - angles[0]))
        return self._kernel_cache

    def __getstate__(self):
        data = self.__dict__.copy()
        data.pop("_gravity_spline", None)
        data.pop("_grid_cache", None)
        data.pop("_kernel_cache", None)
        return data


def _for_kernels(values, dtype) -> np.ndarray:
    """``values`` as a C-contiguous, writable array of ``dtype`` (copied only when it is not one)."""
    array = np.asarray(values, dtype=dtype)
    if array.flags.c_contiguous and array.flags.writeable:
        return array
    return np.array(array, dtype=dtype, order="C")


def _kernels():
    """``synergysim.protocol._kernels``, imported on first use (numba's import costs about 0.2 s)."""
    from synergysim.protocol import _kernels

    return _kernels


def _corners(table, corner):
    """The four corners of the (angle, level, muscle) ``table`` around the flat indices
    ``corner`` of the lower ones: (angle, level), (angle, level + 1), (angle + 1, level),
    (angle + 1, level + 1); one take each (from the table seen from the corner's offset, so the
    indices are not shifted)."""
    n_levels, n_names = table.shape[1:]
    flat = table.reshape(-1)
    return (flat.take(corner), flat[n_names:].take(corner), flat[n_levels * n_names:].take(corner),
            flat[(n_levels + 1) * n_names:].take(corner))


def _blend(one_minus_du, du, one_minus_dv, dv, f00, f01, f10, f11):
    """The bilinear blend of four corners: along the activation, then along the angle (the one
    copy of the evaluator's interpolation: every path gives the same bits), i.e.
    ``one_minus_du * (one_minus_dv * f00 + dv * f01) + du * (one_minus_dv * f10 + dv * f11)``,
    computed in place in the corners' arrays (fresh from :func:`_corners`, of the result's shape;
    they are overwritten)."""
    low = np.multiply(one_minus_dv, f00, out=f00)
    low += np.multiply(dv, f01, out=f01)
    high = np.multiply(one_minus_dv, f10, out=f10)
    high += np.multiply(dv, f11, out=f11)
    low *= one_minus_du
    high *= du
    low += high
    return low


class PatternTorques:
    """The muscle torque of a set of activation patterns at any angles, for searches that ask
    for the same patterns at many angles (the resting-angle search of
    :class:`synergysim.evolve.StaticRestingAngle`: the walk along its angle grid, then the
    root finding inside the bracket).

    The patterns are checked and carried to the model's muscles once, and each muscle's cell in
    the activation table (level and fraction) is found once per pattern; the grid angles' cells
    and moment arms are found once per grid. An evaluation then only reads the table's corners
    and blends them. The arithmetic is that of :meth:`TorqueSurface.muscle_torque` (the same
    operations in the same order), so the torques are the same to the last bit
    (``tests/protocol/test_protocol_fast.py``).

    Parameters
    ----------
    surface : TorqueSurface
        With its activation table (``activation_step`` set).
    activations : array, shape (n_patterns, n_channels)
        Activations in [0, 1], the task's channels (``surface.channels``).
    grid_deg : array, shape (n_grid,), optional
        Angles (degrees, inside the model's range) :meth:`grid_torque` evaluates at.
    compiled : bool, default=True
        Evaluate in the compiled loops of ``synergysim.protocol._kernels`` (the same bits,
        ``tests/protocol/test_kernels.py``; a model of more than
        ``synergysim.protocol._kernels.MAX_MUSCLES`` muscles uses numpy); False: numpy's
        operations, the reference they are held to. :meth:`walk` needs them.
    """

    #: grid angles per block of :meth:`grid_bounds`
    block = 8

    def __init__(self, surface: TorqueSurface, activations, *, grid_deg=None, compiled: bool = True):
        _, muscle_act = surface._model_activations(np.atleast_2d(np.asarray(activations, dtype=float)))
        if muscle_act.ndim != 2:
            raise InputError("activations", f"expected one pattern per row (n_patterns, {len(surface.channels)}), "
                                            f"got shape {np.shape(activations)}")
        self._surface = surface
        self.n_patterns = muscle_act.shape[0]
        n_levels, n_names = surface._force_table.shape[1:]
        level, self._fraction = surface._activation_cells(muscle_act)
        self._one_minus_fraction = 1 - self._fraction
        self._column = level * n_names + np.arange(n_names)  # flat index of (level, muscle) in an angle's table
        self._bound_row = np.ascontiguousarray((level + np.arange(n_names) * (n_levels - 1)).T)  # (muscle, cell) rows
        self._grid = self._bounds = None
        if grid_deg is not None:
            self._grid, self._bounds = surface._grid_tables(grid_deg, self.block)
        # the compiled loops (synergysim.protocol._kernels: the same bits) for up to MAX_MUSCLES muscles
        self.compiled = bool(compiled) and n_names <= _kernels().MAX_MUSCLES
        if self.compiled:
            force, arms, angle0, step = surface._kernel_tables()
            # (what every loop reads: the tables, their shape, each pattern's level columns and fractions)
            self._tables = (force, n_levels, n_names)
            self._patterns = tuple(_for_kernels(v, t) for v, t in ((self._column, np.int64),
                                                                    (self._one_minus_fraction, float), (self._fraction, float)))
            self._at_angles = (angle0, step, arms)
            if self._grid is not None:
                offset, one_minus_du, du, grid_arms = self._grid
                self._grid_cells = (_for_kernels(offset, np.int64), _for_kernels(np.reshape(one_minus_du, -1), float),
                                    _for_kernels(np.reshape(du, -1), float), _for_kernels(grid_arms, float))

    def muscle_torque(self, angle_deg, rows) -> np.ndarray:
        """Muscle torque (N·m, task-positive) of pattern ``rows[j]`` at ``angle_deg[j]``.

        ``angle_deg`` (degrees, inside the model's range: not checked again) and ``rows``
        (indices of the patterns) are 1-D arrays of one length; returns that shape.
        """
        surface = self._surface
        n_levels, n_names = surface._force_table.shape[1:]
        if self.compiled:
            return _kernels().torque_at_angles(*self._tables, *self._at_angles, *self._patterns,
                                               _for_kernels(angle_deg, float), _for_kernels(rows, np.int64))
        i, du = surface._angle_cells(np.asarray(angle_deg, dtype=float))
        corner = (i * (n_levels * n_names))[:, None] + self._column[rows]
        force = _blend(1 - du, du, self._one_minus_fraction[rows], self._fraction[rows],
                       *_corners(surface._force_table, corner))
        force *= surface._arm_at(i, du)
        return np.add.reduce(force, axis=-1)

    def grid_torque(self, index, rows) -> np.ndarray:
        """Muscle torque (N·m) of pattern ``rows[j]`` at the grid angles ``grid_deg[index[:, j]]``.

        ``index`` (n_steps, n_rows) indices into ``grid_deg`` (given at construction), ``rows``
        (n_rows,) indices of the patterns; returns (n_steps, n_rows). Every pattern's data are
        broadcast along the steps, the grid angles' cells and moment arms read from the grid's.
        """
        if self._grid is None:
            raise InputError("grid_deg", "PatternTorques was made without grid_deg; grid_torque needs it")
        offset, one_minus_du, du, arms = self._grid
        if self.compiled:
            return _kernels().grid_torque(*self._tables, *self._grid_cells, *self._patterns,
                                          _for_kernels(index, np.int64), _for_kernels(rows, np.int64))
        corner = offset[index][..., None] + self._column[rows][None]
        force = _blend(one_minus_du.take(index, axis=0), du.take(index, axis=0), self._one_minus_fraction[rows],
                       self._fraction[rows], *_corners(self._surface._force_table, corner))
        force *= arms.take(index, axis=0)
        return np.add.reduce(force, axis=-1)

    def walk(self, grid_deg, gravity_grid, pending, first, direction, sign, counter, start_deg, net_start, *,
             negate: bool):
        """The resting-angle search's walk along the grid (``synergysim.protocol._kernels.walk_grid``):
        ``(bracket_lo, bracket_hi, net_lo, net_hi)`` (degrees, N·m; NaN for a pattern that meets
        no zero before the grid's end), each pattern of ``pending`` taken from grid index
        ``first`` in ``direction`` until its net torque ``muscle + gravity_grid - counter``
        (negated with ``negate``) turns against ``sign``. None without the compiled loops or a grid."""
        if not self.compiled or self._grid is None:
            return None
        n = self.n_patterns
        out = [np.full(n, np.nan) for _ in range(4)]
        as_int = [_for_kernels(v, np.int64) for v in (pending, first, direction)]
        as_float = [_for_kernels(np.broadcast_to(v, (n,)), float) for v in (sign, counter, start_deg, net_start)]
        _kernels().walk_grid(*self._tables, *self._grid_cells, *self._patterns, _for_kernels(grid_deg, float),
                             _for_kernels(gravity_grid, float), *as_int, *as_float, bool(negate), *out)
        return tuple(out)

    def refine(self, rows, lo, hi, f_lo, f_hi, counter, *, gravity_spline, negate: bool, tolerance_deg: float):
        """The zeros of the net torque ``muscle + gravity - counter`` (negated with ``negate``)
        of patterns ``rows`` in the brackets ``[lo, hi]`` (degrees) where it is ``f_lo`` and
        ``f_hi`` (N·m, finite), to ``tolerance_deg``
        (``synergysim.protocol._kernels.refine``: the Illinois method of
        :meth:`synergysim.evolve.StaticRestingAngle._refine`, the same bits), the gravity moment
        from ``gravity_spline`` (a ``CubicSpline``). None without the compiled loops."""
        if not self.compiled:
            return None
        arrays = [_for_kernels(np.broadcast_to(v, np.shape(lo)), float) for v in (lo, hi, f_lo, f_hi, counter)]
        return _kernels().refine(*self._tables, *self._at_angles, *self._patterns,
                                 _for_kernels(gravity_spline.x, float), _for_kernels(gravity_spline.c, float),
                                 _for_kernels(rows, np.int64), *arrays, bool(negate), float(tolerance_deg))

    def grid_bounds(self, rows):
        """Bounds of :meth:`grid_torque` over blocks of :attr:`block` consecutive grid angles
        (block ``b``: ``grid_deg[b * block:(b + 1) * block]``), for the patterns ``rows``.

        Returns ``(low, high, slack)``, each (n_rows, n_blocks), N·m: at every angle of block
        ``b`` the torque of pattern ``rows[j]`` lies in ``[low - slack, high + slack]``. Each
        muscle's tendon force there is a blend of four table entries of its activation cell in
        the block's angle cells (so between their least and largest), times a moment arm
        between the block's least and largest; ``slack`` (1e-9 of the sum of the largest
        terms, the same for every pattern) covers the rounding of the evaluation and of the
        bounds, some 1e-15 of it. None when the table has no such bounds (a negative or
        non-finite tendon force).
        """
        if self._bounds is None:
            return None
        table, slack = self._bounds  # (n_names * (n_levels - 1), 2 * n_blocks), (n_blocks,)
        both = table.take(self._bound_row[:, rows], axis=0).sum(axis=0)  # (n_rows, 2 * n_blocks), summed over muscles
        n_blocks = slack.size
        return both[:, :n_blocks], both[:, n_blocks:], np.broadcast_to(slack, (both.shape[0], n_blocks))

    def block_bounds(self, rows, blocks):
        """:meth:`grid_bounds` of pattern ``rows[j]`` in block ``blocks[j]`` only: ``(low, high,
        slack)``, each (n_rows,) (the same bounds, summed over the muscles in the same order), or None."""
        if self._bounds is None:
            return None
        table, slack = self._bounds
        cells = self._bound_row[:, rows]  # (n_names, n_rows)
        blocks = np.asarray(blocks)
        low = table[cells, blocks].sum(axis=0)
        high = table[cells, blocks + slack.size].sum(axis=0)
        return low, high, slack[blocks]


def _every_other(n: int) -> np.ndarray:
    """Indices 0, 2, 4, ... of a grid of ``n`` points, always ending with its last point."""
    index = np.arange(0, n, 2)
    return index if index[-1] == n - 1 else np.append(index, n - 1)


def _refine(table, rows, levels, n_rows, n_levels):
    """A table on (rows, levels) of a grid, linearly interpolated to every point of the grid."""
    along_levels = np.stack([[np.interp(np.arange(n_levels), levels, table[i, :, j]) for j in range(table.shape[2])]
                             for i in range(table.shape[0])], axis=0).transpose(0, 2, 1)
    return np.stack([[np.interp(np.arange(n_rows), rows, along_levels[:, k, j]) for j in range(table.shape[2])]
                     for k in range(n_levels)], axis=0).transpose(2, 0, 1)


def torque_surface(model) -> TorqueSurface:
    """The model's :class:`TorqueSurface` with default steps, built once per model and cached on it."""
    return model.cached("surface", lambda: TorqueSurface(model))
