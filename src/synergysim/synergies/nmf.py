"""Muscle synergies by non-negative matrix factorisation (scikit-learn ``NMF``).

X (n_samples, n_muscles) ≈ C @ W: ``W`` (n_synergies, n_muscles) the synergy weights (each row
scaled to unit norm), ``C`` (n_samples, n_synergies) their activation coefficients. With X shaped
(time, muscles), scikit-learn's ``fit_transform`` gives C and ``components_`` gives W.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from synergysim.errors import InputError
from synergysim.synergies.vaf import vaf, vaf_per_muscle


@dataclass
class NMFResult:
    """One factorisation: ``weights`` (k, n_muscles) unit-norm rows, ``coefficients`` (n, k),
    ``vaf`` total, ``vaf_per_muscle`` (n_muscles,), ``reconstruction_error`` (Frobenius)."""

    weights: np.ndarray
    coefficients: np.ndarray
    vaf: float
    vaf_per_muscle: np.ndarray
    reconstruction_error: float

    @property
    def n_synergies(self) -> int:
        return self.weights.shape[0]


def check_matrix(X, *, name: str = "X") -> np.ndarray:
    """X as a float array (n_samples, n_muscles), non-negative and finite, else InputError."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise InputError(name, f"expected a 2-D matrix (samples x muscles), got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InputError(name, "has NaN or infinite values")
    if np.any(X < 0):
        raise InputError(name, f"NMF needs non-negative data; minimum is {X.min():g}")
    if not np.any(X > 0):
        raise InputError(name, "is all zero")
    return X


def fit_nmf(X, n_synergies: int, *, n_restarts: int = 10, random_state: int = 0, max_iter: int = 2000,
            tol: float = 1e-6) -> NMFResult:
    """Best of ``n_restarts`` NMF fits (random initialisations; lowest reconstruction error).

    Parameters
    ----------
    X : array (n_samples, n_muscles), non-negative
        Envelopes over time, or the activation table (trials x muscles).
    n_synergies : int
        Number of synergies k (1 <= k <= n_muscles).
    n_restarts : int, default=10
        Random restarts; the fit with the least error is kept.
    random_state : int, default=0
        Seed of the first restart (restart i uses random_state + i).
    """
    X = check_matrix(X)
    if not 1 <= int(n_synergies) <= X.shape[1]:
        raise InputError("n_synergies", f"must be 1 to {X.shape[1]} (the number of muscles), got {n_synergies}")
    if n_restarts < 1:
        raise InputError("n_restarts", f"must be at least 1, got {n_restarts}")
    best = None
    with fitting():
        for restart in range(n_restarts):
            fit = nmf_once(X, int(n_synergies), init="random", random_state=random_state + restart,
                           max_iter=max_iter, tol=tol)
            if best is None or fit[0] < best[0]:
                best = fit
    return nmf_result(X, *best)


@contextmanager
def fitting():
    """The setting every NMF fit runs in: one BLAS thread (muscle matrices are small, 7 columns:
    threads cost more than they save) and scikit-learn's ConvergenceWarning silenced (a fit that
    reaches ``max_iter`` is still a fit; restarts and the error decide which one is kept)."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        yield


def nmf_once(X: np.ndarray, n_synergies: int, *, init: str, random_state: int, max_iter: int, tol: float,
             coefficients=None, weights=None) -> tuple[float, np.ndarray, np.ndarray]:
    """One scikit-learn NMF fit (coordinate descent) of a checked X: ``(error, C, W)``.

    ``init`` is scikit-learn's ("random", "nndsvd", ...); "custom" starts from ``coefficients``
    (n_samples, k) and ``weights`` (k, n_muscles). Run it inside :func:`fitting`.
    """
    from sklearn.decomposition import NMF

    model = NMF(n_components=int(n_synergies), init=init, random_state=random_state, max_iter=max_iter, tol=tol)
    if init == "custom":
        C = model.fit_transform(X, W=coefficients, H=weights)
    else:
        C = model.fit_transform(X)
    return float(model.reconstruction_err_), C, model.components_


def nmf_result(X: np.ndarray, error: float, C: np.ndarray, W: np.ndarray) -> NMFResult:
    """The :class:`NMFResult` of one fit: W's rows scaled to unit norm (C scaled inversely)."""
    norms = np.linalg.norm(W, axis=1)
    norms[norms == 0] = 1.0
    W, C = W / norms[:, None], C * norms[None, :]
    X_hat = C @ W
    return NMFResult(W, C, vaf(X, X_hat), vaf_per_muscle(X, X_hat), float(error))
