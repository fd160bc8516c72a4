"""Compiled loops of the fast evaluator (numba): a population's muscle torque at any angles and the
walk of the resting-angle search along its angle grid, pattern by pattern.

They do the arithmetic of :class:`synergysim.protocol.fast.PatternTorques`' numpy operations (the
bilinear blend of :func:`synergysim.protocol.fast._blend`, the moment arm of ``_arm_at``, the sum
over the muscles in the order of numpy's ``add.reduce``) in the same order, so they give the same
torques to the last bit; ``tests/protocol/test_kernels.py`` holds them to the numpy evaluator.
What they save is numpy's cost per call: the search asks for a few hundred patterns at a time,
many times, and each numpy operation on arrays that small costs more in its call than in its
arithmetic.

Compiled at import and cached beside this file (numba's ``cache=True``): about 3 s once per
installation, a fraction of a second per process after that.
"""

from __future__ import annotations

import warnings

import numba
import numpy as np

#: Whether numba can cache the loops (False once it has said it cannot: :func:`_compiled`).
_cached = True


def _compiled(**options):
    """``numba.njit`` with its cache (``cache=True``) where numba finds a folder it can write (beside
    this file, else the user's cache folder, or ``NUMBA_CACHE_DIR``); without one, compiled in
    each process (about 3 s at import), with one warning that says so."""
    def decorate(function):
        global _cached
        if _cached:
            try:
                return numba.njit(cache=True, **options)(function)
            except RuntimeError as error:  # numba: "cannot cache function ...: no locator available"
                _cached = False
                warnings.warn(f"synergysim: numba cannot cache the resting-angle search's compiled loops ({error}); "
                              "they are compiled in every process (about 3 s): set NUMBA_CACHE_DIR to a writable "
                              "folder", RuntimeWarning, stacklevel=2)
        return numba.njit(**options)(function)
    return decorate


#: Muscles a sum handles in numpy's order (:func:`_sum_as_numpy`): numpy's pairwise sum splits
#: longer rows in halves, which the kernels do not follow.
MAX_MUSCLES = 128


@_compiled(inline="always")
def _sum_as_numpy(v, n):
    """``numpy.add.reduce`` of the ``n`` (at most 128) doubles ``v``, in numpy's order: one by one
    below 8, else in 8 running sums combined pairwise, the rest added one by one."""
    if n < 8:
        total = 0.0
        for j in range(n):
            total += v[j]
        return total
    r0, r1, r2, r3, r4, r5, r6, r7 = v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]
    i = 8
    while i < n - (n % 8):
        r0 += v[i]
        r1 += v[i + 1]
        r2 += v[i + 2]
        r3 += v[i + 3]
        r4 += v[i + 4]
        r5 += v[i + 5]
        r6 += v[i + 6]
        r7 += v[i + 7]
        i += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        total += v[i]
        i += 1
    return 0.0 + total


@_compiled(inline="always")
def _tendon_force(force, c, n_names, up, one_minus_dv, dv, one_minus_du, du):
    """The bilinear blend of ``synergysim.protocol.fast._blend`` of the table's four corners from
    the flat index ``c`` of the lower one: along the activation, then along the angle."""
    low = one_minus_dv * force[c]
    low += dv * force[c + n_names]
    high = one_minus_dv * force[c + up]
    high += dv * force[c + up + n_names]
    low *= one_minus_du
    high *= du
    low += high
    return low


@_compiled(inline="always")
def _grid_pattern_torque(force, n_levels, n_names, offset, one_minus_du, du, arms, g, column, one_minus_dv, dv, r, v):
    """Muscle torque (N·m) of pattern ``r`` at grid angle ``g`` (``PatternTorques.grid_torque``)."""
    up = n_levels * n_names
    for m in range(n_names):
        tendon = _tendon_force(force, offset[g] + column[r, m], n_names, up, one_minus_dv[r, m], dv[r, m],
                               one_minus_du[g], du[g])
        v[m] = tendon * arms[g, m]
    return _sum_as_numpy(v, n_names)


@_compiled(inline="always")
def _pattern_torque_at(force, n_levels, n_names, angle0_deg, step_deg, arms, column, one_minus_dv, dv, angle, r, v):
    """Muscle torque (N·m) of pattern ``r`` at ``angle`` (degrees; ``PatternTorques.muscle_torque``)."""
    n_angles = arms.shape[0]
    up = n_levels * n_names
    u = min(max((angle - angle0_deg) / step_deg, 0.0), n_angles - 1.000001)
    i = int(u)
    du = u - i
    a = 1 - du
    i1 = min(i + 1, n_angles - 1)
    for m in range(n_names):
        tendon = _tendon_force(force, i * up + column[r, m], n_names, up, one_minus_dv[r, m], dv[r, m], a, du)
        v[m] = tendon * (a * arms[i, m] + du * arms[i1, m])
    return _sum_as_numpy(v, n_names)


@_compiled()
def torque_at_angles(force, n_levels, n_names, angle0_deg, step_deg, arms, column, one_minus_dv, dv, angle_deg, rows):
    """Muscle torque (N·m) of pattern ``rows[j]`` at ``angle_deg[j]`` (``PatternTorques.muscle_torque``).

    ``force``: the tendon-force table (angles, levels, muscles) flattened; ``arms`` (angles,
    muscles) the moment arms on the table's angles, ``angle0_deg`` the first and ``step_deg``
    their step; ``column``, ``one_minus_dv``, ``dv`` (patterns, muscles) each pattern's level
    column and fractions."""
    out = np.empty(angle_deg.size)
    v = np.empty(n_names)
    for j in range(angle_deg.size):
        out[j] = _pattern_torque_at(force, n_levels, n_names, angle0_deg, step_deg, arms, column, one_minus_dv, dv,
                                    angle_deg[j], rows[j], v)
    return out


@_compiled()
def grid_torque(force, n_levels, n_names, offset, one_minus_du, du, arms, column, one_minus_dv, dv, index, rows):
    """Muscle torque (N·m) of pattern ``rows[j]`` at grid angles ``index[:, j]`` (``PatternTorques.grid_torque``)."""
    n_steps, n_rows = index.shape
    out = np.empty((n_steps, n_rows))
    v = np.empty(n_names)
    for s in range(n_steps):
        for j in range(n_rows):
            out[s, j] = _grid_pattern_torque(force, n_levels, n_names, offset, one_minus_du, du, arms, index[s, j],
                                             column, one_minus_dv, dv, rows[j], v)
    return out


@_compiled()
def walk_grid(force, n_levels, n_names, offset, one_minus_du, du, arms, column, one_minus_dv, dv, grid_deg,
              gravity_grid, pending, first, direction, sign, counter, start_deg, net_start, negate,
              bracket_lo, bracket_hi, net_lo, net_hi):
    """The walk of :meth:`synergysim.evolve.StaticRestingAngle.resting_angles_and_torque`: each
    pattern ``p`` of ``pending`` goes from grid index ``first[p]`` in ``direction[p]`` (±1) until
    its net torque ``(muscle + gravity - counter)`` (negated with ``negate``) times ``sign[p]``
    is no longer positive; there its bracket (the grid angle and the one before it, or its start)
    and the net torque at both ends are written to ``bracket_lo``, ``bracket_hi``, ``net_lo``,
    ``net_hi`` (left as they are for a pattern that reaches the grid's end first)."""
    last = grid_deg.size - 1
    v = np.empty(n_names)
    for p in pending:
        g = first[p]
        d = direction[p]
        before = net_start[p]
        steps = 0
        while 0 <= g <= last:
            net = (_grid_pattern_torque(force, n_levels, n_names, offset, one_minus_du, du, arms, g, column,
                                        one_minus_dv, dv, p, v) + gravity_grid[g]) - counter[p]
            if negate:
                net = -net
            if net * sign[p] <= 0:
                far = grid_deg[g]
                near = grid_deg[g - d] if steps > 0 else start_deg[p]
                if near <= far:
                    bracket_lo[p], bracket_hi[p], net_lo[p], net_hi[p] = near, far, before, net
                else:
                    bracket_lo[p], bracket_hi[p], net_lo[p], net_hi[p] = far, near, net, before
                break
            before = net
            g += d
            steps += 1


@_compiled(inline="always")
def _piecewise_cubic(x, breaks, coefficients):
    """A cubic spline's value at ``x`` inside its breakpoints (``scipy.interpolate.CubicSpline``:
    its ``x`` and ``c``, shape (4, intervals)), in scipy's arithmetic: the interval ``[x_i,
    x_{i+1})`` (the last one closed), then ``c3 + c2 s + c1 s^2 + c0 s^3`` summed from the
    constant term, ``s = x - x_i`` and its powers taken by repeated products."""
    n = breaks.size
    if x >= breaks[n - 1]:
        i = n - 2
    else:
        low, high = 0, n - 2
        while low < high:  # the i with breaks[i] <= x < breaks[i + 1]
            mid = (low + high + 1) // 2
            if breaks[mid] <= x:
                low = mid
            else:
                high = mid - 1
        i = low
    s = x - breaks[i]
    k = coefficients.shape[0]
    total = 0.0
    power = 1.0
    for term in range(k):
        total = total + coefficients[k - term - 1, i] * power
        if term < k - 1:
            power *= s
    return total


@_compiled()
def spline_at(x, breaks, coefficients):
    """:func:`_piecewise_cubic` at each of ``x`` (for the tests that hold it to scipy; not loaded at import)."""
    out = np.empty(x.size)
    for j in range(x.size):
        out[j] = _piecewise_cubic(x[j], breaks, coefficients)
    return out


@_compiled(error_model="numpy")
def refine(force, n_levels, n_names, angle0_deg, step_deg, arms, column, one_minus_dv, dv, breaks, coefficients,
           rows, lo, hi, f_lo, f_hi, counter, negate, tolerance_deg):
    """The zeros of the net torque in the brackets ``[lo, hi]`` of patterns ``rows``
    (:meth:`synergysim.evolve.StaticRestingAngle._refine`, bracket by bracket: the Illinois
    method, at most 60 steps, each bracket's arithmetic in its order). ``f_lo``, ``f_hi`` the net
    torque at the ends; the gravity moment the spline of ``breaks``, ``coefficients``
    (:func:`_piecewise_cubic`); ``counter`` per bracket, ``negate`` as in :func:`walk_grid`."""
    out = np.empty(lo.size)
    v = np.empty(n_names)
    for j in range(lo.size):
        a, b, fa, fb = lo[j], hi[j], f_lo[j], f_hi[j]
        x = 0.5 * (a + b)
        side = 0.0
        for _ in range(60):
            guess = (a * fb - b * fa) / (fb - fa)
            if not (np.isfinite(guess) and guess > a and guess < b):
                guess = 0.5 * (a + b)
            f_guess = (_pattern_torque_at(force, n_levels, n_names, angle0_deg, step_deg, arms, column, one_minus_dv,
                                          dv, guess, rows[j], v)
                       + _piecewise_cubic(guess, breaks, coefficients)) - counter[j]
            if negate:
                f_guess = -f_guess
            if np.sign(f_guess) == np.sign(fa):  # the end with the same sign moves; the stale one is halved
                a, fa = guess, f_guess
                if side == 1.0:
                    fb = 0.5 * fb
                side = 1.0
            else:
                if side == -1.0:
                    fa = 0.5 * fa
                b, fb = guess, f_guess
                side = -1.0
            x = guess
            if abs(f_guess) < 1e-8 or b - a < tolerance_deg:
                break
        out[j] = x
    return out


def _load() -> None:
    """Compile (or load from numba's cache) every loop now, on a tiny table: at import, so that a
    process that forks workers after importing this module (the study's forkserver) hands them
    the loops ready, instead of each worker loading them at its first search."""
    force = np.zeros(2 * 2 * 1)
    arms = np.zeros((2, 1))
    cells = np.zeros((1, 1), dtype=np.int64)
    fractions = np.zeros((1, 1))
    one = np.zeros(1)
    index = np.zeros(1, dtype=np.int64)
    grid = np.array([0.0, 1.0])
    spline = np.zeros((4, 1))
    torque_at_angles(force, 2, 1, 0.0, 1.0, arms, cells, fractions, fractions, one, index)
    grid_torque(force, 2, 1, np.zeros(2, dtype=np.int64), np.ones(2), np.zeros(2), arms, cells, fractions, fractions,
                np.zeros((1, 1), dtype=np.int64), index)
    walk_grid(force, 2, 1, np.zeros(2, dtype=np.int64), np.ones(2), np.zeros(2), arms, cells, fractions, fractions,
              grid, np.zeros(2), index, index, index + 1, np.ones(1), one, one, np.ones(1), False,
              np.full(1, np.nan), np.full(1, np.nan), np.full(1, np.nan), np.full(1, np.nan))
    refine(force, 2, 1, 0.0, 1.0, arms, cells, fractions, fractions, grid, spline, index, one, np.ones(1), -np.ones(1),
           np.ones(1), one, False, 1e-4)


_load()
