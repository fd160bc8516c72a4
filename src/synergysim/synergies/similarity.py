"""Similarity of synergies between subjects or conditions: cosine similarity, optimal matching."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
import pandas as pd

from synergysim.errors import InputError


def cosine_similarity_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Cosine similarity of every row of A (k_a, m) with every row of B (k_b, m): (k_a, k_b).

    >>> cosine_similarity_matrix(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([[1.0, 1.0]])).round(4)
    array([[0.7071],
           [0.7071]])
    """
    A, B = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(B, float))
    if A.shape[1] != B.shape[1]:
        raise InputError("synergies", f"weights over {A.shape[1]} and {B.shape[1]} muscles cannot be compared")
    na, nb = np.linalg.norm(A, axis=1), np.linalg.norm(B, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nan_to_num((A @ B.T) / np.outer(na, nb))


@dataclass
class SynergyMatch:
    """Optimal one-to-one pairing of two synergy sets: ``pairs`` [(i, j)], their ``similarities``,
    and ``mean`` similarity (over the min(k_a, k_b) pairs)."""

    pairs: list[tuple[int, int]]
    similarities: np.ndarray
    mean: float


def match_synergies(A: np.ndarray, B: np.ndarray) -> SynergyMatch:
    """Pair synergies of A and B to maximise the total cosine similarity
    (the Hungarian algorithm, ``scipy.optimize.linear_sum_assignment``).

    The same three synergies in another order are paired back, each with similarity 1:

    >>> A = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
    >>> match = match_synergies(A, A[[2, 0, 1]])
    >>> match.pairs, round(match.mean, 12)
    ([(0, 1), (1, 2), (2, 0)], 1.0)
    """
    from scipy.optimize import linear_sum_assignment

    S = cosine_similarity_matrix(A, B)
    rows, cols = linear_sum_assignment(S, maximize=True)
    sims = S[rows, cols]
    return SynergyMatch([(int(i), int(j)) for i, j in zip(rows, cols)], sims, float(np.mean(sims)))


def synergy_similarity(weights: dict, *, muscles=None) -> pd.DataFrame:
    """Mean matched cosine similarity between every pair of groups (subjects, conditions).

    ``weights`` maps a group label to its weights (k, n_muscles) or a
    :class:`~synergysim.synergies.rank.SynergyResult`. Returns a DataFrame with columns a, b,
    n_a, n_b, mean_similarity, min_similarity.
    """
    rows = []
    items = {key: getattr(value, "weights", value) for key, value in weights.items()}
    for a, b in combinations(items, 2):
        match = match_synergies(items[a], items[b])
        rows.append({"a": a, "b": b, "n_a": len(items[a]), "n_b": len(items[b]),
                     "mean_similarity": match.mean, "min_similarity": float(match.similarities.min())})
    return pd.DataFrame(rows, columns=["a", "b", "n_a", "n_b", "mean_similarity", "min_similarity"])
