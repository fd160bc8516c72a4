"""Variance accounted for (uncentred), total and per muscle.

VAF = 1 - ||X - X̂||² / ||X||² (uncentred, as usual for muscle synergies: Torres-Oviedo et al.
2006, J Neurophysiol 96:1530; Clark et al. 2010, J Neurophysiol 103:844 use VAF >= 90 % overall
and >= 75 % per muscle).
"""

from __future__ import annotations

import numpy as np


def vaf(X: np.ndarray, X_hat: np.ndarray) -> float:
    """Uncentred VAF of the whole matrix (1 = perfect); NaN if X is all zero.

    ``1 - |X - X_hat|² / |X|²``: a reconstruction at 90 % of every value leaves 1 % unexplained.

    >>> X = np.array([[1.0, 2.0], [3.0, 4.0]])
    >>> vaf(X, X), round(vaf(X, 0.9 * X), 6), vaf(X, np.zeros_like(X))
    (1.0, 0.99, 0.0)
    """
    X, X_hat = np.asarray(X, float), np.asarray(X_hat, float)
    total = float(np.sum(X**2))
    return float(1.0 - np.sum((X - X_hat) ** 2) / total) if total > 0 else float("nan")


def vaf_per_muscle(X: np.ndarray, X_hat: np.ndarray) -> np.ndarray:
    """Uncentred VAF of each column (muscle) of X, shape (n_muscles,); NaN for an all-zero column.

    >>> vaf_per_muscle(np.array([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0]]), np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]))
    array([1.  , 0.75,  nan])
    """
    X, X_hat = np.asarray(X, float), np.asarray(X_hat, float)
    total = np.sum(X**2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(total > 0, 1.0 - np.sum((X - X_hat) ** 2, axis=0) / total, np.nan)
