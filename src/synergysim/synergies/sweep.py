"""The rank sweep: NMF of every number of synergies of a matrix, and the study's synergy tables.

The VAF curve needs a fit of every rank 1 ... max, not only up to the first one that reaches the
threshold. The sweep costs what the matrix needs rather than a fixed number of long fits:

- **warm starts**: rank k (k >= 2) first starts from rank k - 1's fit plus one new component, the
  non-negative rank-1 part of the positive residual (the construction of NNDSVD, Boutsidis &
  Gallopoulos 2008, Pattern Recognition 41:1350, applied to max(X - C W, 0));
- **restarts until two agree**: random restarts (seeds ``random_state``, ``random_state + 1``
  ...) follow, at most ``n_restarts`` of them, and stop as soon as the two best fits of the rank
  agree within ``restart_tolerance`` in VAF;
- **scikit-learn's own stopping rule**: coordinate descent to ``tol`` 1e-4 (relative to the first
  iteration's projected gradient) or ``max_iter`` 200 iterations, scikit-learn's defaults (the
  VAFs of the planted and synthetic-study tables of the tests stay within 5e-4 of fits of 2000
  iterations to 1e-6);
- **ranks at the matrix's size**: from rank ``n_samples`` on an exact factorisation exists, so a
  rank above the number of samples gets the warm start only (restarts cannot do better).

With ``warm_start=False, restart_tolerance=0, tol=1e-6, max_iter=2000`` every rank is the best of
``n_restarts`` random fits, exactly as :func:`~synergysim.synergies.fit_nmf` gives it (the sweep
of the study before issue 13). The defaults choose the same number of synergies with VAFs within
0.001 of it, on a paper-sized study 25 times faster (``tests/synergies/test_sweep.py``,
``benchmarks/bench_synergies.py``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synergysim.errors import InputError
from synergysim.synergies.nmf import NMFResult, fitting, nmf_once, nmf_result
from synergysim.synergies.rank import VAF_THRESHOLD, SynergyResult, choose_n_synergies, named_matrix

#: Columns of the synergy table: one row per scope, synergy and muscle of the chosen number.
SYNERGY_COLUMNS = ["scope", "n_synergies", "synergy", "muscle", "weight", "vaf"]
#: Columns of the VAF table: one row per scope and number of synergies fitted.
SYNERGY_VAF_COLUMNS = ["scope", "n_synergies", "vaf", "min_muscle_vaf", "chosen"]


def sweep_synergies(X, *, vaf_threshold: float = VAF_THRESHOLD, muscle_vaf_threshold: float | None = None,
                    n_synergies: int | None = None, max_synergies: int | None = None, n_restarts: int = 10,
                    random_state: int = 0, muscles=None, tol: float = 1e-4, max_iter: int = 200,
                    warm_start: bool = True, restart_tolerance: float = 1e-4) -> SynergyResult:
    """Synergies of X fitted at every rank 1 ... ``max_synergies``, the number chosen by VAF.

    Chooses as :func:`~synergysim.synergies.extract_synergies` does (the fewest synergies that
    reach the thresholds; the largest rank if none does) but fits every rank, so ``vaf_by_rank``
    and ``fits`` hold the whole VAF curve.

    Parameters
    ----------
    X : array or DataFrame (n_samples, n_muscles), non-negative
        Activations (trials x muscles) or envelopes (time x muscles); a DataFrame's columns name
        the muscles.
    vaf_threshold : float, default=0.9
        Smallest overall VAF accepted (Torres-Oviedo et al. 2006; Clark et al. 2010).
    muscle_vaf_threshold : float, optional
        Smallest VAF accepted for every muscle (e.g. 0.75, Clark et al. 2010); off by default.
    n_synergies : int, optional
        Fix the number instead of choosing it (the curve is still fitted).
    max_synergies : int, optional
        Largest rank fitted (default: the number of muscles).
    n_restarts : int, default=10
        Most random restarts per rank (after the warm start); fewer when two fits agree.
    random_state : int, default=0
        Seed of the first random restart (restart i uses random_state + i).
    muscles : sequence of str, optional
        Column names (default: a DataFrame's columns, else m1, m2 ...).
    tol : float, default=1e-4
        scikit-learn's stopping tolerance of one fit (relative to its first iteration).
    max_iter : int, default=200
        Most coordinate-descent iterations of one fit.
    warm_start : bool, default=True
        Start each rank from the previous rank's fit plus a new component (rank 1 from NNDSVD)
        before the random restarts.
    restart_tolerance : float, default=1e-4
        Stop the restarts of a rank once its two best fits agree within this VAF (0: run all
        ``n_restarts``).

    Returns
    -------
    SynergyResult
        The chosen fit, ``vaf_by_rank`` of every rank fitted and ``fits`` {rank: NMFResult}.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> W = np.array([[1.0, 0.9, 0.8, 0.1, 0.0, 0.1, 0.0], [0.0, 0.1, 0.0, 0.9, 1.0, 0.2, 0.8]])
    >>> X = rng.gamma(2.0, 1.0, (60, 2)) @ W + 0.01 * rng.random((60, 7))
    >>> result = sweep_synergies(X)
    >>> result.n_synergies, len(result.vaf_by_rank)
    (2, 7)
    """
    if not 0 < vaf_threshold <= 1:
        raise InputError("vaf_threshold", f"must lie in (0, 1], got {vaf_threshold}")
    for name, value in (("n_restarts", n_restarts), ("max_iter", max_iter)):
        if int(value) < 1:
            raise InputError(name, f"must be at least 1, got {value}")
    for name, value in (("tol", tol), ("restart_tolerance", restart_tolerance)):
        if not value >= 0:
            raise InputError(name, f"must be zero or positive, got {value}")
    X, muscles = named_matrix(X, muscles)
    if n_synergies is not None and not 1 <= int(n_synergies) <= X.shape[1]:
        raise InputError("n_synergies", f"must be 1 to {X.shape[1]} (the number of muscles), got {n_synergies}")
    top = X.shape[1] if max_synergies is None else min(int(max_synergies), X.shape[1])
    top = max(top, 1 if n_synergies is None else int(n_synergies))
    fits = fit_ranks(X, top, n_restarts=int(n_restarts), random_state=int(random_state), tol=float(tol),
                     max_iter=int(max_iter), warm_start=bool(warm_start), restart_tolerance=float(restart_tolerance))
    chosen = int(n_synergies) if n_synergies is not None else choose_n_synergies(
        fits, vaf_threshold=vaf_threshold, muscle_vaf_threshold=muscle_vaf_threshold)
    fit = fits[chosen]
    curve = pd.DataFrame([{"n_synergies": k, "vaf": f.vaf, "min_muscle_vaf": float(np.nanmin(f.vaf_per_muscle))}
                          for k, f in sorted(fits.items())])
    return SynergyResult(chosen, fit.weights, fit.coefficients, fit.vaf, fit.vaf_per_muscle, curve, muscles, fits)


def fit_ranks(X: np.ndarray, top: int, *, n_restarts: int = 10, random_state: int = 0, tol: float = 1e-4,
              max_iter: int = 200, warm_start: bool = True, restart_tolerance: float = 1e-4) -> dict[int, NMFResult]:
    """The best NMF fit of a checked X at every rank 1 ... ``top`` (see :func:`sweep_synergies`)."""
    total = float(np.sum(X**2))
    n_samples = X.shape[0]
    fits: dict[int, NMFResult] = {}
    previous = None
    with fitting():
        for rank in range(1, top + 1):
            found = []  # (error, C, W), in the order fitted
            if warm_start and previous is not None:
                C, W = _with_new_component(X, *previous)
                found.append(nmf_once(X, rank, init="custom", random_state=random_state, max_iter=max_iter,
                                      tol=tol, coefficients=C, weights=W))
            if not (found and rank > n_samples):
                for restart in range(n_restarts):
                    found.append(nmf_once(X, rank, init="random", random_state=random_state + restart,
                                          max_iter=max_iter, tol=tol))
                    if restart_tolerance > 0 and len(found) >= 2:
                        best, second = sorted(error for error, _, _ in found)[:2]
                        if (second**2 - best**2) / total <= restart_tolerance:
                            break
            error, C, W = min(found, key=lambda fit: fit[0])
            previous = (C, W)
            fits[rank] = nmf_result(X, error, C, W)
    return fits


def _with_new_component(X: np.ndarray, C: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A start for rank k + 1: the fit (C, W) of rank k plus the non-negative rank-1 part of the
    positive residual (NNDSVD of max(X - C W, 0)); entries floored at a small positive value so
    coordinate descent can move them."""
    residual = np.maximum(X - C @ W, 0.0)
    floor = 1e-6 * float(X.mean())
    if np.any(residual > 0):
        u, s, vt = np.linalg.svd(residual, full_matrices=False)
        c, w = np.sqrt(s[0]) * np.abs(u[:, 0]), np.sqrt(s[0]) * np.abs(vt[0])
    else:
        c, w = np.zeros(X.shape[0]), np.zeros(X.shape[1])
    return (np.hstack([C, np.maximum(c, floor)[:, None]]), np.vstack([W, np.maximum(w, floor)[None, :]]))


def synergy_tables(activations: pd.DataFrame, options: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """NMF synergies of the activation table (trials x muscles), pooled and per subject.

    Parameters
    ----------
    activations : DataFrame
        The long activation table (recording, trial, subject, muscle, activation).
    options : dict
        Keywords of :func:`sweep_synergies` (the study's ``[synergies]`` section; None = default).

    Returns
    -------
    synergies : DataFrame (:data:`SYNERGY_COLUMNS`)
        One row per scope ("pooled", then each subject), synergy and muscle: the weights of the
        chosen number of synergies and that fit's VAF.
    synergy_vaf : DataFrame (:data:`SYNERGY_VAF_COLUMNS`)
        The VAF (and the smallest muscle VAF) of every number of synergies from 1 to
        ``max_synergies`` (default: the number of muscles), the chosen one marked. The choice is
        the first number that reaches the VAF threshold; the larger numbers show how much each
        further synergy explains.

    A scope's matrix has one row per trial (sorted by recording and trial; a trial with a NaN
    left out) and the muscles in the order RF VL VM ST BF MG TA, then the others by name
    (:func:`synergysim.emg.analysis.activation_matrix`); a scope of fewer than 2 trials is skipped.
    """
    from synergysim.emg.analysis import activation_matrix

    options = {key: value for key, value in options.items() if value is not None}
    rows, vaf_rows = [], []
    scopes = [("pooled", None)] + [(str(s), s) for s in sorted(activations["subject"].dropna().unique())]
    for scope, subject in scopes:
        matrix = activation_matrix(activations, subject=subject, order="canonical", sort=True, duplicates="first")
        if len(matrix) < 2:
            continue
        result = sweep_synergies(matrix, **options)
        for index, synergy in enumerate(np.asarray(result.weights), start=1):
            for muscle, weight in zip(result.muscles, synergy):
                rows.append({"scope": scope, "n_synergies": int(result.n_synergies), "synergy": index,
                             "muscle": str(muscle), "weight": float(weight), "vaf": float(result.vaf)})
        for rank, fit in sorted(result.fits.items()):
            vaf_rows.append({"scope": scope, "n_synergies": int(rank), "vaf": float(fit.vaf),
                             "min_muscle_vaf": float(np.nanmin(fit.vaf_per_muscle)),
                             "chosen": int(rank) == int(result.n_synergies)})
    return pd.DataFrame(rows, columns=SYNERGY_COLUMNS), pd.DataFrame(vaf_rows, columns=SYNERGY_VAF_COLUMNS)
