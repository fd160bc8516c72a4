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

#: The NMF defaults of every entry point (:func:`fit_nmf`, :func:`~synergysim.synergies.extract_synergies`,
#: :func:`~synergysim.synergies.sweep_synergies`, the study's ``[synergies]`` section, the
#: ``synergies`` command): one table, so every entry point chooses the same number of synergies.
#:
#: - ``n_restarts`` 10 random restarts at most per rank, seeds ``random_state`` (0), +1, ...;
#: - ``tol`` 1e-4 and ``max_iter`` 200: scikit-learn's own stopping rule and defaults for one fit
#:   (coordinate descent; ``tol`` relative to the first iteration's projected gradient). On the
#:   planted and synthetic-study tables of the tests the VAFs stay within 5e-4 of fits of 2000
#:   iterations to 1e-6 and the chosen numbers are the same (``tests/synergies/test_sweep.py``);
#: - ``warm_start`` True: rank k starts first from rank k - 1's fit plus one new component;
#: - ``restart_tolerance`` 1e-4: a rank's restarts stop once its two best fits agree within this VAF.
NMF_DEFAULTS: dict[str, int | float | bool] = {
    "n_restarts": 10, "random_state": 0, "tol": 1e-4, "max_iter": 200, "warm_start": True, "restart_tolerance": 1e-4,
}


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


def check_fit_options(*, n_restarts, max_iter, tol, restart_tolerance=0.0) -> None:
    """InputError naming the option unless ``n_restarts`` and ``max_iter`` are at least 1 and
    ``tol`` and ``restart_tolerance`` are zero or positive."""
    for name, value in (("n_restarts", n_restarts), ("max_iter", max_iter)):
        if isinstance(value, bool) or int(value) < 1:
            raise InputError(name, f"must be at least 1, got {value}")
    for name, value in (("tol", tol), ("restart_tolerance", restart_tolerance)):
        if not value >= 0:
            raise InputError(name, f"must be zero or positive, got {value}")


def fit_nmf(X, n_synergies: int, *, n_restarts: int = NMF_DEFAULTS["n_restarts"],
            random_state: int = NMF_DEFAULTS["random_state"], max_iter: int = NMF_DEFAULTS["max_iter"],
            tol: float = NMF_DEFAULTS["tol"]) -> NMFResult:
    """Best of ``n_restarts`` NMF fits of one rank (random initialisations; lowest reconstruction error).

    The number of synergies is chosen by :func:`~synergysim.synergies.extract_synergies`; this is
    one rank alone, every restart from a random start (no warm start).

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
    max_iter, tol : default=200, 1e-4
        scikit-learn's stopping rule of one fit (:data:`NMF_DEFAULTS`).

    Examples
    --------
    Activations made of two planted synergies (a quadriceps one and a hamstrings one) come back
    with the planted weights:

    >>> from synergysim.synergies import match_synergies
    >>> W = np.array([[1.0, 0.8, 0.9, 0.1, 0.0, 0.0, 0.1], [0.0, 0.1, 0.0, 0.9, 1.0, 0.6, 0.2]])
    >>> X = np.random.default_rng(0).uniform(0, 1, size=(40, 2)) @ W
    >>> result = fit_nmf(X, 2)
    >>> result.vaf > 0.9999, match_synergies(W, result.weights).mean > 0.99
    (True, True)
    """
    X = check_matrix(X)
    if not 1 <= int(n_synergies) <= X.shape[1]:
        raise InputError("n_synergies", f"must be 1 to {X.shape[1]} (the number of muscles), got {n_synergies}")
    check_fit_options(n_restarts=n_restarts, max_iter=max_iter, tol=tol)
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
