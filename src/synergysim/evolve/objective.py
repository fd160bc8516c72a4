"""The objective the searches work on: a joint's torque function, a target, and the paper's fitness.

Everything in :mod:`synergysim.evolve` sees the joint only through :class:`TorqueFunction`, a
small protocol (muscle torque and gravity moment at a joint angle, vectorised over activation
patterns, and the channels the patterns hold). The OpenSim joint of
:func:`synergysim.protocol.knee_torque_function` satisfies it, and so do the analytic
:class:`synergysim.evolve.analytic.LinearJointTorque` and its knee the tests use.

Conventions: joint angle in degrees (the knee: flexion, 0 = straight); torque in N·m with the
torque function's own sign (the knee: extension positive); activations in [0, 1], one per channel
of :func:`torque_channels` (the knee: RF VL VM ST BF MG TA, :data:`synergysim.recording.CANONICAL_MUSCLES`).

The counter-torque protocol (Feldotto et al. 2022, Sec. "From Muscle Activation to Simulation
Control"): a torque opposing the muscles is raised until the joint is back at the trial's angle,
so at equilibrium ``muscle_torque(angle) + gravity_moment(angle) - counter_torque = 0``. The
target torque here is the muscle torque at that angle; the counter torque is
``target_torque + gravity_moment(angle)``, for any joint and sign convention.

The paper's fitness (Sec. "Genetic Algorithms to Compute Optimal Muscle Activation") is
``cos(|a_current - a_target|)`` with the angles in radians: ``a_target`` the trial's joint angle,
``a_current`` the angle at which the joint comes to rest under an individual's activations and
the natural pattern's counter torque. :func:`paper_loss` is the one copy of the loss every
search minimises.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES, canonical_muscle_name

#: The knee's channel count (the default channel set, :data:`CANONICAL_MUSCLES`).
N_MUSCLES = len(CANONICAL_MUSCLES)

#: The knee's agonists for its extension task, the paper's quadriceps (Feldotto et al. 2022).
KNEE_AGONISTS: tuple[str, ...] = ("RF", "VL", "VM")


@runtime_checkable
class TorqueFunction(Protocol):
    """What the searches need from a joint model.

    ``muscle_torque(angle_deg, activations)``: joint torque of the muscles in N·m (the knee:
    extension positive) with ``activations`` of shape ``(..., n)``, the last axis in the order of
    ``channels``, and ``angle_deg`` (degrees; the knee: flexion) a scalar or an array
    broadcasting against ``activations.shape[:-1]``; returns an array of the broadcast shape
    (e.g. angles ``(m, 1)`` with activations ``(1, k, n)`` give ``(m, k)``).

    ``gravity_moment(angle_deg)``: joint moment of the distal segments' weight in N·m (same
    sign as the torque), vectorised over ``angle_deg``.

    ``angle_range_deg``: (lo, hi) degrees the joint can reach.

    Optional attributes, read by :func:`torque_channels`, :func:`torque_agonists` and
    :func:`torque_angle_sign`:

    - ``channels``: tuple of channel names, the order of the activations' last axis (default
      the knee's seven, :data:`CANONICAL_MUSCLES`);
    - ``agonists``: the channels acting in the task's direction (the knee: RF VL VM);
    - ``torque_angle_sign``: +1 when a positive torque drives the angle up, -1 when it drives it
      down (default -1, the knee: an extension torque reduces flexion).
    """

    angle_range_deg: tuple[float, float]

    def muscle_torque(self, angle_deg, activations) -> np.ndarray: ...

    def gravity_moment(self, angle_deg) -> np.ndarray: ...


#: The name before any joint: the knee's torque function is a :class:`TorqueFunction`.
KneeTorqueFunction = TorqueFunction


def torque_channels(torque_function) -> tuple[str, ...]:
    """The channels of ``torque_function``'s activations, in the order of their last axis.

    ``torque_function.channels`` if it has one, else the knee's seven (:data:`CANONICAL_MUSCLES`).
    Raises :class:`InputError` (``channels``) for an empty set or a name given twice.
    """
    channels = getattr(torque_function, "channels", CANONICAL_MUSCLES)
    if isinstance(channels, str):
        raise InputError("channels", f"expected a sequence of channel names, got the string {channels!r}")
    channels = tuple(str(c) for c in channels)
    if not channels:
        raise InputError("channels", "the torque function has no channels")
    twice = sorted({c for c in channels if channels.count(c) > 1})
    if twice:
        raise InputError("channels", f"channel(s) {', '.join(twice)} given twice in {' '.join(channels)}")
    return channels


def torque_angle_sign(torque_function) -> float:
    """+1.0 when a positive torque of ``torque_function`` drives its angle up, -1.0 when down.

    ``torque_function.torque_angle_sign`` if it has one, else -1.0 (the knee: extension torque
    positive, flexion angle positive). Raises :class:`InputError` for anything but +1 or -1.
    """
    sign = getattr(torque_function, "torque_angle_sign", -1)
    if isinstance(sign, (bool, np.bool_)) or sign not in (1, -1):
        raise InputError("torque_angle_sign", f"must be +1 or -1, got {sign!r}")
    return float(sign)


def torque_agonists(torque_function, *, angle_deg: float | None = None, target_torque_nm: float = 1.0) -> tuple[str, ...]:
    """The channels acting in the task's direction (their torque has the target's sign).

    ``torque_function.agonists`` if it has one (each must be one of its channels); else the
    knee's RF VL VM when the channels are the knee's seven; else the channels whose torque
    at ``angle_deg`` (default: the middle of the range) has the sign of ``target_torque_nm``
    (positive when it is 0).
    """
    channels = torque_channels(torque_function)
    agonists = getattr(torque_function, "agonists", None)
    if agonists is not None:
        agonists = tuple(str(c) for c in agonists)
        unknown = [c for c in agonists if c not in channels]
        if not agonists or unknown:
            raise InputError("agonists", f"agonists {' '.join(agonists) or '(none)'} must be among the channels {' '.join(channels)}")
        return agonists
    if channels == CANONICAL_MUSCLES:
        return KNEE_AGONISTS
    if angle_deg is None:
        angle_deg = 0.5 * sum(float(v) for v in torque_function.angle_range_deg)
    gains = channel_gains(torque_function, float(angle_deg))
    along = gains * (1.0 if target_torque_nm >= 0 else -1.0) > 0
    return tuple(c for c, a in zip(channels, along) if a)


def channel_gains(torque_function, angle_deg: float) -> np.ndarray:
    """Torque change (N·m) from activation 0 to 1 of each channel alone at ``angle_deg``, shape (n,)."""
    n = len(torque_channels(torque_function))
    probes = np.vstack([np.zeros(n), np.eye(n)])
    torques = np.asarray(torque_function.muscle_torque(angle_deg, probes), dtype=float)
    return torques[1:] - torques[0]


def _resolve_channel(label, channels: tuple[str, ...]) -> str | None:
    """The channel of ``channels`` that ``label`` names: itself (a channel may be a model
    muscle's own name), else its canonical name through the alias table."""
    text = str(label)
    if text in channels:
        return text
    canonical = canonical_muscle_name(text)
    return canonical if canonical in channels else None


def activation_vector(activations, *, source: str = "activations", channels=CANONICAL_MUSCLES) -> np.ndarray:
    """Activations as a float array of shape (n,) in the order of ``channels``.

    ``activations`` is a mapping channel -> value (a channel by its own name, e.g. a model
    muscle's, or by any alias of :func:`synergysim.recording.canonical_muscle_name`; channels
    not given are 0) or a sequence of n values. Raises :class:`InputError` naming ``source`` for
    an unknown channel, a channel given twice (``RF`` and ``rect_fem``), a wrong length or a value
    outside [0, 1].
    """
    channels = tuple(channels)
    n = len(channels)
    if isinstance(activations, Mapping):
        vector = np.zeros(n)
        given: dict[str, object] = {}
        for name, value in activations.items():
            channel = _resolve_channel(name, channels)
            if channel is None:
                raise InputError(source, f"unknown muscle {name!r} (expected {', '.join(channels)})")
            if channel in given:
                raise InputError(source, f"muscle {channel} is given twice ({given[channel]!r} and {name!r})")
            given[channel] = name
            try:
                vector[channels.index(channel)] = float(value)
            except (TypeError, ValueError):
                raise InputError(source, f"activation of {channel} is not a number: {value!r}") from None
    else:
        try:
            vector = np.asarray(activations, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(source, f"expected {n} numbers ({' '.join(channels)}), got {activations!r}") from None
        if vector.shape != (n,):
            raise InputError(source, f"expected {n} activations ({' '.join(channels)}), got {vector.size}")
    if not np.all(np.isfinite(vector)) or vector.min() < 0.0 or vector.max() > 1.0:
        bad = int(np.argmax(~np.isfinite(vector) | (vector < 0) | (vector > 1)))
        raise InputError(source, f"activation of {channels[bad]} must be in [0, 1], got {vector[bad]:g}")
    return vector


def activation_dict(vector, channels=CANONICAL_MUSCLES) -> dict[str, float]:
    """An (n,) activation array as ``{channel: value}`` in the order of ``channels``."""
    values = np.asarray(vector, dtype=float).reshape(-1)
    channels = tuple(channels)
    if values.shape != (len(channels),):
        raise ValueError(f"{values.size} activations for {len(channels)} channels {' '.join(channels)}")
    return {m: float(v) for m, v in zip(channels, values)}


def rescale_max_gene(activations) -> np.ndarray:
    """The paper's maximal-voluntary-effort rule: scale each pattern so its largest gene is 1.

    Rows that are all zero become all ones (the only pattern with a gene at 1 on that ray).
    Works on shape (n,) or (..., n) for any number of channels n.

    Note: a channel whose muscles do not cross the joint (the knee's tibialis anterior)
    satisfies the rule at 1 at no cost in torque. Any pattern of the other channels becomes
    admissible with it at 1, and the rule then does not restrict them at all (on the knee the
    solution-space ranges with and without the rule are the same;
    ``tests/evolve/test_model_knee.py``). An evolved TA near 1 is therefore no finding, and it
    lowers the agonists' share of the summed activation; compare patterns over the joint's own
    channels (drop TA) when this matters. Where every channel crosses the joint the rule binds.
    """
    X = np.array(activations, dtype=float)
    peak = X.max(axis=-1, keepdims=True)
    safe = np.where(peak > 0, peak, 1.0)
    X = np.where(peak > 0, X / safe, 1.0)
    return np.clip(X, 0.0, 1.0)


def reachable_torque_range(torque_function: TorqueFunction, angle_deg: float) -> tuple[float, float]:
    """The least and greatest muscle torque (N·m) any activation pattern gives at ``angle_deg``.

    Each channel's torque depends only on its own activation and grows monotonically with it (its
    sign set by its moment arm), so the extremes are at corners of the unit cube: all channels of
    positive torque at 1 and the others at 0 for the maximum, and the reverse for the minimum. The
    corner is found by probing each channel alone, then evaluated exactly.
    """
    gain = channel_gains(torque_function, angle_deg)
    positive = (gain > 0).astype(float)
    negative = (gain < 0).astype(float)
    lo, hi = np.asarray(torque_function.muscle_torque(angle_deg, np.vstack([negative, positive])), dtype=float)
    return float(lo), float(hi)


def check_search_size(generations, population) -> None:
    """:class:`InputError` (``generations`` / ``population``) unless at least 1 and 2."""
    if int(generations) < 1:
        raise InputError("generations", f"must be at least 1, got {generations}")
    if int(population) < 2:
        raise InputError("population", f"must be at least 2, got {population}")


def paper_fitness(resting_angle_deg, target_angle_deg) -> np.ndarray:
    """``cos(|a_current - a_target|)`` with the angle difference in radians (1 = on target).

    Both arguments broadcast (one target angle per pattern in the batched GA)."""
    difference = np.radians(np.abs(np.asarray(resting_angle_deg, dtype=float) - np.asarray(target_angle_deg, dtype=float)))
    return np.cos(np.minimum(difference, np.pi))


def paper_loss(resting_angle_deg, torque_nm, *, target_angle_deg, target_torque_nm, tie_break: float) -> tuple[np.ndarray, np.ndarray]:
    """The loss every search minimises, and the paper's fitness: ``(loss, fitness)``.

    ``loss = 1 - fitness + tie_break * |torque - target| / max(|target|, 1 N·m)`` with
    ``fitness = paper_fitness(resting_angle_deg, target_angle_deg)``; the arguments broadcast
    (one target per pattern in the batched GA). Why the tie-break: :class:`RestingAngleObjective`.
    """
    fitness = paper_fitness(resting_angle_deg, target_angle_deg)
    target = np.asarray(target_torque_nm, dtype=float)
    residual = np.abs(np.asarray(torque_nm, dtype=float) - target) / np.maximum(np.abs(target), 1.0)
    return 1.0 - fitness + tie_break * residual, fitness


@dataclass(frozen=True)
class EvolveTarget:
    """What an evolved pattern must reproduce.

    Attributes
    ----------
    angle_deg : float
        The trial's joint angle (degrees; the knee: flexion), the GA's target angle.
    target_torque_nm : float
        Muscle torque to reproduce at ``angle_deg`` (N·m; the knee: extension positive).
    gravity_moment_nm : float
        Gravity moment at ``angle_deg`` (N·m, the torque's sign).
    counter_torque_nm : float
        The counter torque that holds the joint at ``angle_deg`` against ``target_torque_nm``:
        ``target_torque_nm + gravity_moment_nm`` (N·m, applied against the muscles; the knee:
        in flexion).
    reachable_torque_nm : (float, float)
        Least and greatest muscle torque any pattern gives at this angle.
    natural : ndarray of shape (n,) or None
        The natural (EMG-derived) pattern the target came from, if any.
    channels : tuple of str
        The channels of the patterns, in order (the torque function's; default the knee's seven).
    agonists : tuple of str
        The channels acting in the task's direction (:func:`torque_agonists`; the knee: RF VL VM).
    """

    angle_deg: float
    target_torque_nm: float
    gravity_moment_nm: float
    counter_torque_nm: float
    reachable_torque_nm: tuple[float, float]
    natural: np.ndarray | None = None
    channels: tuple[str, ...] = CANONICAL_MUSCLES
    agonists: tuple[str, ...] = KNEE_AGONISTS


def make_target(
    torque_function: TorqueFunction,
    *,
    angle_deg: float,
    target_torque_nm: float | None = None,
    natural_activations=None,
) -> EvolveTarget:
    """The target for a trial: from a torque, or from the natural pattern's own torque.

    Exactly one of ``target_torque_nm`` and ``natural_activations`` (a mapping channel -> value
    or n values in the torque function's channel order) gives the torque; giving both uses the
    torque and keeps the pattern for comparison. Raises :class:`InputError` (``angle_deg`` /
    ``target_torque_nm``) if the angle is outside the joint's range or no pattern can produce the
    torque, stating the reachable range.
    """
    channels = torque_channels(torque_function)
    lo_angle, hi_angle = (float(v) for v in torque_function.angle_range_deg)
    angle_deg = float(angle_deg)
    if not np.isfinite(angle_deg) or not lo_angle - 1e-6 <= angle_deg <= hi_angle + 1e-6:
        raise InputError("angle_deg", f"joint angle {angle_deg:g} deg is outside the model's range {lo_angle:g} to {hi_angle:g} deg")
    angle_deg = min(max(angle_deg, lo_angle), hi_angle)  # a range end given in round numbers
    natural = None
    if natural_activations is not None:
        natural = activation_vector(natural_activations, source="natural_activations", channels=channels)
    if target_torque_nm is None:
        if natural is None:
            raise InputError("target_torque_nm", "give a target torque or the natural activations it comes from")
        target_torque_nm = float(np.asarray(torque_function.muscle_torque(angle_deg, natural[None, :]))[0])
    target_torque_nm = float(target_torque_nm)
    lo, hi = reachable_torque_range(torque_function, angle_deg)
    if not np.isfinite(target_torque_nm) or not lo <= target_torque_nm <= hi:
        raise InputError(
            "target_torque_nm",
            f"no activation pattern produces {target_torque_nm:g} N·m at {angle_deg:g} deg; "
            f"the reachable range is {lo:.1f} to {hi:.1f} N·m",
        )
    gravity = float(np.asarray(torque_function.gravity_moment(angle_deg)))
    return EvolveTarget(
        angle_deg=angle_deg,
        target_torque_nm=target_torque_nm,
        gravity_moment_nm=gravity,
        counter_torque_nm=target_torque_nm + gravity,
        reachable_torque_nm=(lo, hi),
        natural=natural,
        channels=channels,
        agonists=torque_agonists(torque_function, angle_deg=angle_deg, target_torque_nm=target_torque_nm),
    )


class StaticRestingAngle:
    """Resting joint angle from the static torque balance (fast, exact at equilibrium).

    The net torque on the joint is ``N(angle) = muscle_torque(angle, a) + gravity_moment(angle)
    - counter_torque``. Released at ``start_angle_deg``, the joint moves the way N drives it
    (:func:`torque_angle_sign`; the knee extends, towards smaller angles, while its extension
    torque ``N > 0`` and flexes while ``N < 0``); quasi-statically it stops at the first zero of N
    it meets in that direction, which is a stable one (N changes sign against the motion), or at
    the end of the range if there is none. Zeros are bracketed on a grid of ``step_deg`` and
    refined by the Illinois method to ``tolerance_deg``, vectorised over a population.

    Internally N is taken with the sign that drives the angle down (the knee's own sign, so
    nothing changes there; negated where a positive torque drives the angle up).

    Parameters
    ----------
    torque_function : TorqueFunction
    step_deg : float, default=1.0
        Grid step for bracketing zeros (degrees); zeros closer together than this may be missed.
    tolerance_deg : float, default=1e-4
        Root tolerance (degrees).
    compiled : bool, default=True
        With a torque function that has per-pattern torques (the fast evaluator's), walk the grid
        and evaluate the torques in its compiled loops (``synergysim.protocol._kernels``): the
        same resting angles bit for bit (``tests/protocol/test_kernels.py``); False: numpy's
        operations, the reference they are held to.
    """

    name = "static"

    def __init__(self, torque_function: TorqueFunction, *, step_deg: float = 1.0, tolerance_deg: float = 1e-4,
                 compiled: bool = True):
        self.torque_function = torque_function
        self.compiled = bool(compiled)
        # True where a positive torque drives the angle up: N is negated to drive it down
        self._negate = torque_angle_sign(torque_function) > 0
        self.step_deg = float(step_deg)
        self.tolerance_deg = float(tolerance_deg)
        lo, hi = (float(v) for v in torque_function.angle_range_deg)
        self.angle_range_deg = (lo, hi)
        n = max(2, int(np.ceil((hi - lo) / self.step_deg)) + 1)
        self._grid = np.linspace(lo, hi, n)
        self._gravity_grid = np.asarray(torque_function.gravity_moment(self._grid), dtype=float)

    def net_torque(self, angle_deg, activations, counter_torque_nm) -> np.ndarray:
        """``muscle_torque + gravity_moment - counter_torque`` (N·m) at ``angle_deg`` for each
        pattern, with the sign that drives the angle down (the knee's: extension positive)."""
        muscle = np.asarray(self.torque_function.muscle_torque(angle_deg, activations), dtype=float)
        gravity = np.asarray(self.torque_function.gravity_moment(angle_deg), dtype=float)
        return self._down(muscle + gravity - counter_torque_nm)

    def _down(self, net):
        return -net if self._negate else net

    def _muscle(self, A):
        """``(muscle, on_grid, bounds, walk, refine)`` for patterns ``A``: ``muscle(angle_deg (N,), rows (N,))``
        the muscle torque of patterns ``A[rows]`` at the angles; ``on_grid(index (c, m), rows
        (m,), inside)`` that of pattern ``rows[j]`` at the grid angles ``index[:, j]`` (where
        ``inside``, 0 elsewhere, or anything: ignored there); ``bounds`` the evaluator's bounds
        of the torque over blocks of grid angles, ``(of_rows, at_blocks, block)``: ``of_rows(rows)``
        those of every block, ``at_blocks(rows, blocks)`` those of one block per pattern (None
        when the evaluator has no such call) and the block size; or None; ``walk`` and ``refine``
        the evaluator's compiled walk along the grid and root finding (``PatternTorques.walk``,
        ``PatternTorques.refine``, the latter with the torque function's gravity spline), or None.

        Through the torque function's per-pattern evaluator when it has one
        (``pattern_torques(A, grid_deg=grid)``, e.g. the fast evaluator's: each pattern carried
        to the muscles' tables once, the grid's angles once; the same torques bit for bit), else
        through ``muscle_torque`` (no bounds).
        """
        make = getattr(self.torque_function, "pattern_torques", None)
        if make is None:
            curves = None
        else:  # the compiled loops are the evaluator's default
            curves = make(A, grid_deg=self._grid) if self.compiled else make(A, grid_deg=self._grid, compiled=False)
        if curves is not None:
            has_bounds = callable(getattr(curves, "grid_bounds", None))
            walk = getattr(curves, "walk", None) if self.compiled else None
            refine = None
            spline = getattr(self.torque_function, "gravity_spline", None)
            spline = spline() if spline is not None and self.compiled else None
            if spline is not None and callable(getattr(curves, "refine", None)):
                def refine(rows, lo, hi, counter, f_lo, f_hi):
                    return curves.refine(rows, lo, hi, f_lo, f_hi, counter, gravity_spline=spline,
                                         negate=self._negate, tolerance_deg=self.tolerance_deg)
            return ((lambda angle, rows: np.asarray(curves.muscle_torque(angle, rows), dtype=float)),
                    (lambda index, rows, inside: np.asarray(curves.grid_torque(index, rows), dtype=float)),
                    (curves.grid_bounds, getattr(curves, "block_bounds", None), curves.block) if has_bounds else None,
                    walk, refine)

        def muscle(angle, rows):
            return np.asarray(self.torque_function.muscle_torque(angle, A[rows]), dtype=float)

        def on_grid(index, rows, inside):
            _, column = np.nonzero(inside)  # only the grid angles inside the range
            out = np.zeros(index.shape)
            out[inside] = muscle(self._grid[index[inside]], rows[column])
            return out

        return muscle, on_grid, None, None, None

    def _net(self, muscle, angle, rows, counter):
        """:meth:`net_torque` of patterns ``rows`` through ``muscle`` (see :meth:`_muscle`)."""
        gravity = np.asarray(self.torque_function.gravity_moment(angle), dtype=float)
        return self._down(muscle(angle, rows) + gravity - counter)

    def __call__(self, activations, *, start_angle_deg: float, counter_torque_nm: float) -> np.ndarray:
        """Resting angles (degrees) of patterns ``activations`` (k, n) released at ``start_angle_deg``."""
        A = np.atleast_2d(np.asarray(activations, dtype=float))
        n = A.shape[0]
        lo, hi = self.angle_range_deg
        start = float(start_angle_deg)
        muscle, on_grid, *_ = self._muscle(A)
        everyone = np.arange(n)
        net_start = self._net(muscle, np.full(n, start), everyone, counter_torque_nm)
        # net torque on the grid (grid angles x patterns), one vectorised call
        grid = self._grid
        muscle_grid = on_grid(np.broadcast_to(np.arange(grid.size)[:, None], (grid.size, n)), everyone,
                              np.ones((grid.size, n), bool))
        net_grid = self._down(muscle_grid + self._gravity_grid[:, None] - counter_torque_nm)
        resting = np.full(n, start)
        bracket_lo = np.full(n, np.nan)
        bracket_hi = np.full(n, np.nan)

        for moving, order, end in ((net_start > 0, np.flatnonzero(grid < start)[::-1], lo),
                                   (net_start < 0, np.flatnonzero(grid > start), hi)):
            # grid angles met in the direction of motion, nearest first: the joint stops at the first
            # where the net torque has turned against the motion, else at the end of the range
            if not moving.any():
                continue
            resting[moving] = end
            if not order.size:
                continue
            along_motion = net_grid[order][:, moving] * np.sign(net_start[moving])  # (k, m), > 0: keeps moving
            hit = along_motion <= 0
            found = hit.any(axis=0)
            first = np.argmax(hit, axis=0)
            for i, ok, k in zip(np.flatnonzero(moving), found, first):
                if ok:
                    far = grid[order[k]]
                    near = grid[order[k - 1]] if k > 0 else start
                    bracket_lo[i], bracket_hi[i] = min(near, far), max(near, far)
        todo = np.flatnonzero(np.isfinite(bracket_lo))
        if todo.size:
            counter = np.broadcast_to(np.asarray(counter_torque_nm, dtype=float), (n,))
            resting[todo] = self._refine(muscle, todo, bracket_lo[todo].copy(), bracket_hi[todo].copy(), counter[todo])
        return resting

    def resting_angles(self, activations, *, start_angle_deg, counter_torque_nm) -> np.ndarray:
        """Resting angles (degrees) with one start angle and counter torque per pattern.

        The same rule as :meth:`__call__` (first stable zero of the net torque met in the
        direction of motion, else the end of the range), with ``start_angle_deg`` (degrees of
        flexion) and ``counter_torque_nm`` (N·m) arrays of shape (k,) (or scalars) for the (k, n)
        ``activations``, so the populations of many trials are evaluated in one call. Each
        pattern's answer depends only on its own inputs (no pattern affects another's).

        Each pattern's net torque is taken on the grid angles it meets in its direction of
        motion, nearest first, until it turns against the motion; the root is then refined
        inside that one grid step. With a torque function that has per-pattern torques (the fast
        evaluator's ``pattern_torques``) every pattern is carried to the muscles' tables once,
        for the walk and the refinement alike.
        """
        return self.resting_angles_and_torque(activations, start_angle_deg=start_angle_deg,
                                              counter_torque_nm=counter_torque_nm)[0]

    def resting_angles_and_torque(self, activations, *, start_angle_deg, counter_torque_nm) -> tuple[np.ndarray, np.ndarray]:
        """``(resting angles, muscle torque at the start)``: :meth:`resting_angles` and each
        pattern's muscle torque (N·m) at its start angle, which the search takes anyway (the
        torque function's ``muscle_torque`` there, the same bits)."""
        A = np.atleast_2d(np.asarray(activations, dtype=float))
        n = A.shape[0]
        lo, hi = self.angle_range_deg
        start = np.broadcast_to(np.asarray(start_angle_deg, dtype=float), (n,)).copy()
        counter = np.broadcast_to(np.asarray(counter_torque_nm, dtype=float), (n,)).copy()
        muscle, on_grid, bounds, walk, compiled_refine = self._muscle(A)
        start_torque = muscle(start, np.arange(n))
        net_start = self._down(start_torque + np.asarray(self.torque_function.gravity_moment(start), dtype=float) - counter)
        grid = self._grid
        last = grid.size - 1
        extend, flex = net_start > 0, net_start < 0
        resting = start.copy()
        resting[extend] = lo
        resting[flex] = hi
        sign = np.sign(net_start)
        # grid angles met in the direction of motion, nearest first: index first + direction * s
        direction = np.where(extend, -1, 1)
        first = np.where(extend, np.searchsorted(grid, start, side="left") - 1, np.searchsorted(grid, start, side="right"))
        bracket_lo = np.full(n, np.nan)
        bracket_hi = np.full(n, np.nan)
        pending = np.flatnonzero((extend | flex) & (first >= 0) & (first <= last))
        walked = None if walk is None else walk(grid, self._gravity_grid, pending, first, direction, sign, counter,
                                                start, net_start, negate=self._negate)
        if walked is not None:  # the compiled walk: every grid angle in turn, the same first zero
            bracket_lo, bracket_hi, net_lo, net_hi = walked
            todo = np.flatnonzero(np.isfinite(bracket_lo))
            if todo.size:
                known = np.isfinite(net_lo[todo]).all() and np.isfinite(net_hi[todo]).all()
                found = (compiled_refine(todo, bracket_lo[todo], bracket_hi[todo], counter[todo], net_lo[todo],
                                         net_hi[todo]) if compiled_refine is not None and known else None)
                resting[todo] = found if found is not None else self._refine(
                    muscle, todo, bracket_lo[todo], bracket_hi[todo], counter[todo], f_lo=net_lo[todo], f_hi=net_hi[todo])
            return resting, start_torque
        steps_inside = np.where(extend, first + 1, last - first + 1)  # grid angles ahead of each pattern
        # grid angles where bounds of the torque show the net torque still drives the motion: no
        # zero there, not evaluated (all of them: no zero before the range's end)
        skip = np.zeros(n, dtype=int)
        if bounds is not None and pending.size:
            skip[pending] = self._certified_steps(bounds, pending, first, direction, sign, counter, steps_inside)
        ahead = steps_inside - skip
        pending = pending[ahead[pending] > 0]
        # the net torque at each bracket's ends where the walk has it (NaN: not evaluated, the
        # refinement evaluates it), and at the last angle each pattern was evaluated at (the start)
        net_lo = np.full(n, np.nan)
        net_hi = np.full(n, np.nan)
        last_net = np.where(skip == 0, net_start, np.nan)
        done = 0
        # walk the grid lazily, one angle, then two, four, ... at a time (each angle evaluated once):
        # most patterns meet their zero within a few degrees of the start (or of the angles
        # skipped), so the first rounds settle them; the same first zero as a full sweep
        for size in self._walk_chunks(grid.size):
            if not pending.size:
                break
            size = min(size, int(ahead[pending].max()) - done)
            steps = skip[pending][None, :] + np.arange(done, done + size)[:, None]  # (c, m) steps from the start
            index = first[pending][None, :] + direction[pending][None, :] * steps
            inside = (index >= 0) & (index <= last)
            at = np.minimum(np.maximum(index, 0), last)  # steps beyond the range's ends: evaluated at it, ignored
            net = self._down(on_grid(at, pending, inside) + self._gravity_grid[at] - counter[pending][None, :])
            hit = inside & (net * sign[pending][None, :] <= 0)  # the net torque has turned against the motion
            found = hit.any(axis=0)
            at_hit = np.argmax(hit, axis=0)
            columns = np.arange(pending.size)
            step = steps[at_hit, columns]
            rows = pending[found]
            far = grid[first[rows] + direction[rows] * step[found]]
            previous = np.minimum(np.maximum(first[rows] + direction[rows] * (step[found] - 1), 0), last)
            near = np.where(step[found] > 0, grid[previous], start[rows])
            bracket_lo[rows], bracket_hi[rows] = np.minimum(near, far), np.maximum(near, far)
            # the net torque there: at the hit, and one step before it (in this round, or the
            # last of the previous one, or the start; NaN where that angle was skipped)
            h, c = at_hit[found], columns[found]
            net_far = net[h, c]
            net_near = np.where(h > 0, net[np.maximum(h - 1, 0), c], last_net[rows])
            near_is_lo = near <= far
            net_lo[rows] = np.where(near_is_lo, net_near, net_far)
            net_hi[rows] = np.where(near_is_lo, net_far, net_near)
            last_net[pending] = net[-1]
            done += size
            pending = pending[~found & (done < ahead[pending])]
        todo = np.flatnonzero(np.isfinite(bracket_lo))
        if todo.size:
            resting[todo] = self._refine(muscle, todo, bracket_lo[todo], bracket_hi[todo], counter[todo],
                                         f_lo=net_lo[todo], f_hi=net_hi[todo])
        return resting, start_torque

    def _certified_steps(self, bounds, pending, first, direction, sign, counter, steps_inside):
        """Grid steps each pattern of ``pending`` can pass without evaluating: the steps, from
        its first, inside blocks of grid angles where bounds of its muscle torque (the
        per-pattern evaluator's ``grid_bounds``), of the gravity moment (its values on the grid)
        and the counter torque show the net torque keeps driving the motion by more than the
        rounding of its evaluation; up to the first block without that proof (all its
        ``steps_inside`` if there is none).

        Where the evaluator gives the bounds of one block per pattern (``block_bounds``), the
        block of each pattern's first grid angle is tried first: a pattern without the proof
        there passes nothing (most of a GA's patterns, which start near a balance), and only the
        others' bounds are taken over every block."""
        of_rows, at_blocks, block = bounds
        n_grid = self._grid.size
        starts = np.arange(0, n_grid, block)
        g_low = np.minimum.reduceat(self._gravity_grid, starts)
        g_high = np.maximum.reduceat(self._gravity_grid, starts)
        # the motion goes on while sign * N > 0; N is the torque's sign that drives the angle down
        drives = sign * (-1.0 if self._negate else 1.0)
        skip = np.zeros(pending.size, dtype=int)
        if at_blocks is not None:
            here = first[pending] // block
            found = at_blocks(pending, here)
            if found is None:
                return skip
            low, high, slack = found  # (m,)
            c = counter[pending]
            margin = slack + 1e-9 * (np.maximum(np.abs(g_low[here]), np.abs(g_high[here])) + np.abs(c))
            keeps_moving = np.where(drives[pending] > 0, low + g_low[here] - c > margin, high + g_high[here] - c < -margin)
            if not keeps_moving.any():
                return skip
            chosen = np.flatnonzero(keeps_moving)
        else:
            chosen = np.arange(pending.size)
        rows = pending[chosen]
        found = of_rows(rows)
        if found is None:
            return skip
        low, high, slack = found  # (m, n_blocks)
        c = counter[rows][:, None]
        margin = slack + 1e-9 * (np.maximum(np.abs(g_low), np.abs(g_high))[None, :] + np.abs(c))
        keeps_moving = np.where(drives[rows][:, None] > 0, low + g_low - c > margin, high + g_high - c < -margin)
        f, d = first[rows], direction[rows]
        here = f // block
        blocks = np.arange(starts.size)[None, :]
        ahead = np.where(d[:, None] > 0, blocks >= here[:, None], blocks <= here[:, None])
        stops = ahead & ~keeps_moving
        lowest = np.argmax(stops, axis=1)  # the first such block going up, ...
        highest = starts.size - 1 - np.argmax(stops[:, ::-1], axis=1)  # ... and going down
        up = np.maximum(0, lowest * block - f)
        down = np.maximum(0, f - (np.minimum((highest + 1) * block, n_grid) - 1))
        skip[chosen] = np.where(stops.any(axis=1), np.where(d > 0, up, down), steps_inside[rows])
        return skip

    #: grid angles walked per round in :meth:`resting_angles` (a last round takes the rest; ``()``:
    #: the whole grid in one evaluation, measured slower in ``benchmarks/bench_fitness.py``)
    walk_chunks = (1, 2, 4, 8, 16, 32, 64)

    def _walk_chunks(self, n_grid):
        return tuple(self.walk_chunks) + (n_grid,)

    def _refine(self, muscle, rows, lo, hi, counter, *, f_lo=None, f_hi=None):
        """Zeros of N in the brackets [lo, hi] of patterns ``rows`` by the Illinois method (regula
        falsi that halves the weight of a stale end), vectorised; only unconverged patterns are
        evaluated. ``muscle`` as from :meth:`_muscle`, ``counter`` one value per bracket,
        ``f_lo`` / ``f_hi`` N at the ends where known (NaN or None: evaluated here).

        The brackets still open are kept packed (each step's arrays hold only those), so every
        step is a few whole-array operations on them; each bracket's arithmetic is the same in
        the same order whatever else is being refined."""
        counter = np.broadcast_to(np.asarray(counter, dtype=float), lo.shape)
        f_lo = self._ends(muscle, lo, rows, counter, f_lo)
        f_hi = self._ends(muscle, hi, rows, counter, f_hi)
        x = 0.5 * (lo + hi)
        open_ = np.arange(lo.size)  # the brackets not converged, in order
        a, b, fa, fb, r, c = lo, hi, f_lo, f_hi, np.asarray(rows), counter
        side = np.zeros(lo.size)  # -1: lo was kept last time, +1: hi was kept
        tolerance = self.tolerance_deg
        for _ in range(60):
            if open_.size == 0:
                break
            denominator = fb - fa
            with np.errstate(divide="ignore", invalid="ignore"):
                guess = (a * fb - b * fa) / denominator
            guess = np.where(np.isfinite(guess) & (guess > a) & (guess < b), guess, 0.5 * (a + b))
            f_guess = self._net(muscle, guess, r, c)
            same_as_lo = np.sign(f_guess) == np.sign(fa)
            # move the end with the same sign as f(guess); halve the stale end's value (Illinois)
            a, fa, b, fb = (np.where(same_as_lo, guess, a),
                            np.where(same_as_lo, f_guess, np.where(side == -1, 0.5 * fa, fa)),
                            np.where(same_as_lo, b, guess),
                            np.where(same_as_lo, np.where(side == 1, 0.5 * fb, fb), f_guess))
            side = np.where(same_as_lo, 1.0, -1.0)
            x[open_] = guess
            going = ~((np.abs(f_guess) < 1e-8) | (b - a < tolerance))
            if not going.all():
                open_, a, b, fa, fb, r, c, side = (v[going] for v in (open_, a, b, fa, fb, r, c, side))
        return x

    def _ends(self, muscle, at, rows, counter, known):
        """N at the bracket ends ``at`` of patterns ``rows``: ``known`` where it is a number, else
        evaluated."""
        if known is None:
            return self._net(muscle, at, rows, counter)
        values = np.array(known, dtype=float)
        missing = np.flatnonzero(np.isnan(values))
        if missing.size:
            values[missing] = self._net(muscle, at[missing], np.asarray(rows)[missing], counter[missing])
        return values


class DynamicRestingAngle:
    """Resting joint angle from a forward simulation with the joint free (slow; for validation).

    ``release(start_angle_deg, activations (n,), counter_torque_nm) -> final angle (deg)`` runs the
    simulation until the joint settles (the paper waits "a couple of seconds",
    Sec. "Comparison of EMG derived and GA generated Muscle Activation"); each pattern is one run.
    """

    name = "dynamic"

    def __init__(self, release: Callable[[float, np.ndarray, float], float]):
        self.release = release

    def __call__(self, activations, *, start_angle_deg: float, counter_torque_nm: float) -> np.ndarray:
        A = np.atleast_2d(np.asarray(activations, dtype=float))
        return np.array([float(self.release(float(start_angle_deg), a, float(counter_torque_nm))) for a in A])


class RestingAngleObjective:
    """The paper's fitness for a population, as a loss for minimisers.

    ``evaluate(X)`` returns per pattern: ``fitness`` (paper's cos(|a_current - a_target|)),
    ``resting_angle_deg``, ``knee_torque_nm`` (the joint's muscle torque at the target angle; the
    name kept from the knee) and ``loss`` (:func:`paper_loss`).

    ``loss = 1 - fitness + tie_break * |torque - target| / max(|target|, 1 N·m)``. The
    tie-break term is documented because it departs from the paper: every pattern whose joint runs
    to the same end of the range has the same angle fitness (a plateau, common where the torque
    balance is unstable, e.g. past the peak of the torque-angle curve), and the small residual-torque
    term orders them by how far they are from balancing at the target angle. It can reverse the
    order of two patterns only when their paper fitness differs by less than ``tie_break`` times
    the difference of their relative torque residuals: with the default 1e-6 and residuals of
    order one, fitness differences below about 1e-6, i.e. resting angles within about 0.08 deg of
    the target (1 - cos 0.08 deg = 1e-6) or within about 1e-4 deg of each other 30 deg away from
    it. So it only breaks (near-)ties. Set 0 for the paper's fitness alone.

    Where the balance is unstable (on the knee: the model's maximal extension torque peaks near 30 deg, so
    from about 35 deg on for quadriceps-dominated patterns), even a pattern matching the target
    torque exactly rests elsewhere under the constant counter torque: the knee extends to the
    stable root on the other side of the torque peak or flexes to the end of the range, and the
    best paper fitness stays below 1 (e.g. about 0.78 at 60 deg, the knee settling near 21 deg).
    The GA still ends within a fraction of a percent of the target torque, because the nearer a
    pattern's torque is to balancing at the target angle the nearer that other root lies; judge
    such runs by ``torque_error`` (``EvolveResult.info["equilibrium_stable"]`` flags them).

    Parameters
    ----------
    torque_function : TorqueFunction
    target : EvolveTarget
    evaluator : StaticRestingAngle or DynamicRestingAngle
    max_gene : bool, default=True
        Rescale each pattern so its largest gene is 1 before evaluating (the paper's rule).
    tie_break : float, default=1e-6
    """

    def __init__(self, torque_function: TorqueFunction, target: EvolveTarget, evaluator, *, max_gene: bool = True, tie_break: float = 1e-6):
        self.torque_function = torque_function
        self.target = target
        self.evaluator = evaluator
        self.max_gene = bool(max_gene)
        self.tie_break = float(tie_break)
        self.n_evaluations = 0

    def prepare(self, X) -> np.ndarray:
        """Patterns as evaluated: clipped to [0, 1] and rescaled if ``max_gene``."""
        X = np.clip(np.atleast_2d(np.asarray(X, dtype=float)), 0.0, 1.0)
        return rescale_max_gene(X) if self.max_gene else X

    def evaluate(self, X) -> dict[str, np.ndarray]:
        A = self.prepare(X)
        self.n_evaluations += A.shape[0]
        t = self.target
        resting = np.asarray(self.evaluator(A, start_angle_deg=t.angle_deg, counter_torque_nm=t.counter_torque_nm), dtype=float)
        torque = np.asarray(self.torque_function.muscle_torque(t.angle_deg, A), dtype=float)
        loss, fitness = paper_loss(resting, torque, target_angle_deg=t.angle_deg, target_torque_nm=t.target_torque_nm,
                                   tie_break=self.tie_break)
        return {
            "activations": A,
            "fitness": fitness,
            "resting_angle_deg": resting,
            "knee_torque_nm": torque,
            "loss": loss,
        }
