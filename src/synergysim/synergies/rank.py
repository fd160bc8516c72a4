"""How many synergies: the fewest whose reconstruction accounts for enough variance."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from synergysim.errors import InputError
from synergysim.synergies.nmf import NMFResult, check_matrix, fit_nmf

#: Overall VAF threshold for the number of synergies (Torres-Oviedo et al. 2006; Clark et al. 2010).
VAF_THRESHOLD = 0.90


@dataclass
class SynergyResult:
    """Synergies of one data set.

    ``n_synergies`` chosen; ``weights`` (k, n_muscles) unit-norm rows; ``coefficients`` (n, k);
    ``vaf`` and ``vaf_per_muscle`` of the chosen fit; ``vaf_by_rank`` DataFrame (n_synergies, vaf,
    min_muscle_vaf); ``muscles`` the column names; ``fits`` every rank's :class:`NMFResult`.
    """

    n_synergies: int
    weights: np.ndarray
    coefficients: np.ndarray
    vaf: float
    vaf_per_muscle: np.ndarray
    vaf_by_rank: pd.DataFrame
    muscles: list[str]
    fits: dict[int, NMFResult] = field(default_factory=dict, repr=False)

    def weights_table(self) -> pd.DataFrame:
        """Weights as a DataFrame: one row per synergy (S1, S2 ...), one column per muscle."""
        return pd.DataFrame(self.weights, columns=self.muscles, index=[f"S{i + 1}" for i in range(self.n_synergies)])


def choose_n_synergies(fits: dict[int, NMFResult], *, vaf_threshold: float = VAF_THRESHOLD,
                       muscle_vaf_threshold: float | None = None) -> int:
    """The smallest rank whose VAF reaches ``vaf_threshold`` (and every muscle's VAF reaches
    ``muscle_vaf_threshold``, if given); the largest fitted rank if none does."""
    for k in sorted(fits):
        fit = fits[k]
        if fit.vaf >= vaf_threshold and (muscle_vaf_threshold is None or np.nanmin(fit.vaf_per_muscle) >= muscle_vaf_threshold):
            return k
    return max(fits)


def named_matrix(X, muscles=None) -> tuple[np.ndarray, list[str]]:
    """X (array or DataFrame, samples x muscles) checked (:func:`check_matrix`) and its muscle
    names: ``muscles``, a DataFrame's columns, or m1, m2 ...; InputError when they do not match."""
    if isinstance(X, pd.DataFrame):
        muscles = list(map(str, X.columns)) if muscles is None else list(muscles)
        X = X.to_numpy(float)
    X = check_matrix(X)
    muscles = [f"m{i + 1}" for i in range(X.shape[1])] if muscles is None else list(muscles)
    if len(muscles) != X.shape[1]:
        raise InputError("muscles", f"{len(muscles)} names for {X.shape[1]} columns")
    return X, muscles


def extract_synergies(X, *, vaf_threshold: float = VAF_THRESHOLD, muscle_vaf_threshold: float | None = None,
                      n_synergies: int | None = None, max_synergies: int | None = None, n_restarts: int = 10,
                      random_state: int = 0, muscles=None) -> SynergyResult:
    """Muscle synergies of X with the number chosen by VAF.

    Parameters
    ----------
    X : array or DataFrame (n_samples, n_muscles), non-negative
        Envelopes (time x muscles) or activations (trials x muscles); a DataFrame's columns name
        the muscles.
    vaf_threshold : float, default=0.9
        Smallest overall VAF accepted.
    muscle_vaf_threshold : float, optional
        Smallest VAF accepted for every muscle (e.g. 0.75, Clark et al. 2010); off by default.
    n_synergies : int, optional
        Fix the number instead of choosing it.
    max_synergies : int, optional
        Largest rank tried (default: the number of muscles).
    n_restarts, random_state
        See :func:`~synergysim.synergies.nmf.fit_nmf`.
    """
    if not 0 < vaf_threshold <= 1:
        raise InputError("vaf_threshold", f"must lie in (0, 1], got {vaf_threshold}")
    X, muscles = named_matrix(X, muscles)
    top = X.shape[1] if max_synergies is None else min(int(max_synergies), X.shape[1])
    ranks = [int(n_synergies)] if n_synergies is not None else list(range(1, top + 1))
    fits: dict[int, NMFResult] = {}
    for k in ranks:
        fits[k] = fit_nmf(X, k, n_restarts=n_restarts, random_state=random_state)
        if n_synergies is None and fits[k].vaf >= vaf_threshold and (
                muscle_vaf_threshold is None or np.nanmin(fits[k].vaf_per_muscle) >= muscle_vaf_threshold):
            break
    chosen = int(n_synergies) if n_synergies is not None else choose_n_synergies(
        fits, vaf_threshold=vaf_threshold, muscle_vaf_threshold=muscle_vaf_threshold)
    fit = fits[chosen]
    curve = pd.DataFrame([{"n_synergies": k, "vaf": f.vaf, "min_muscle_vaf": float(np.nanmin(f.vaf_per_muscle))}
                          for k, f in sorted(fits.items())])
    return SynergyResult(chosen, fit.weights, fit.coefficients, fit.vaf, fit.vaf_per_muscle, curve, muscles, fits)
