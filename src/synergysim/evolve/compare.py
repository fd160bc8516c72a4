"""Natural vs evolved activation patterns (Feldotto et al. 2022, Sec. "Comparison of EMG derived
and GA generated Muscle Activation"): similarity, per-muscle differences, and the quadriceps'
share of the summed activation, the paper's one consistent finding being that the quadriceps
dominate in both."""

from __future__ import annotations

import numpy as np

from synergysim.evolve.objective import activation_dict
from synergysim.recording import CANONICAL_MUSCLES

QUADRICEPS = ("RF", "VL", "VM")
#: The muscles that cross the knee (all but TA).
KNEE_MUSCLES = ("RF", "VL", "VM", "ST", "BF", "MG")


def quadriceps_share(activations, *, over=CANONICAL_MUSCLES) -> np.ndarray:
    """(RF + VL + VM) / summed activation of the muscles ``over`` (default all 7), over the last
    axis of patterns in CANONICAL_MUSCLES order (NaN where that sum is 0).

    ``over=KNEE_MUSCLES`` leaves TA out: under the max-gene rule TA can sit at 1 for free (it
    does not cross the knee), which lowers the all-muscle share without saying anything about
    the knee.
    """
    a = np.asarray(activations, dtype=float)
    idx = [CANONICAL_MUSCLES.index(m) for m in QUADRICEPS]
    total = a[..., [CANONICAL_MUSCLES.index(m) for m in over]].sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, a[..., idx].sum(axis=-1) / np.where(total > 0, total, 1.0), np.nan)


def cosine_similarity(a, b) -> float:
    """Cosine of the angle between two patterns (1 = same direction; NaN if one is all zero)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    norm = np.linalg.norm(a) * np.linalg.norm(b)
    return float(a @ b / norm) if norm > 0 else float("nan")


def pearson_r(a, b) -> float:
    """Pearson correlation across the 7 muscles (NaN if either pattern is constant)."""
    from scipy.stats import pearsonr

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(pearsonr(a, b).statistic)


def compare_patterns(natural, evolved, *, natural_torque_nm: float | None = None, evolved_torque_nm: float | None = None) -> dict:
    """Natural vs one evolved pattern (both (7,), CANONICAL_MUSCLES order).

    Returns a dict: ``natural``, ``evolved`` (muscle -> activation), ``difference``
    (evolved - natural per muscle), ``cosine``, ``pearson_r``, ``mean_absolute_difference``,
    ``quadriceps_share`` {natural, evolved}, ``quadriceps_dominant`` {natural, evolved} (share
    above one half), ``quadriceps_share_knee_muscles`` {natural, evolved} (TA left out, see
    :func:`quadriceps_share`), and the torques if given.
    """
    n = np.asarray(natural, dtype=float)
    e = np.asarray(evolved, dtype=float)
    share_n = float(quadriceps_share(n))
    share_e = float(quadriceps_share(e))
    out = {
        "natural": activation_dict(n),
        "evolved": activation_dict(e),
        "difference": activation_dict(e - n),
        "cosine": cosine_similarity(n, e),
        "pearson_r": pearson_r(n, e),
        "mean_absolute_difference": float(np.mean(np.abs(e - n))),
        "quadriceps_share": {"natural": share_n, "evolved": share_e},
        "quadriceps_dominant": {"natural": bool(share_n > 0.5), "evolved": bool(share_e > 0.5)},
        "quadriceps_share_knee_muscles": {
            "natural": float(quadriceps_share(n, over=KNEE_MUSCLES)),
            "evolved": float(quadriceps_share(e, over=KNEE_MUSCLES)),
        },
    }
    if natural_torque_nm is not None:
        out["natural_torque_nm"] = float(natural_torque_nm)
    if evolved_torque_nm is not None:
        out["evolved_torque_nm"] = float(evolved_torque_nm)
    return out


def compare_runs(natural, evolved_patterns) -> dict:
    """Natural vs many evolved patterns (n, 7), e.g. runs with different seeds.

    Returns per-run ``cosine`` and ``pearson_r`` lists, the evolved ``mean`` and ``std`` per muscle,
    and the quadriceps share of the natural pattern and of each run.
    """
    n = np.asarray(natural, dtype=float)
    E = np.atleast_2d(np.asarray(evolved_patterns, dtype=float))
    return {
        "n_runs": int(len(E)),
        "cosine": [cosine_similarity(n, e) for e in E],
        "pearson_r": [pearson_r(n, e) for e in E],
        "evolved_mean": activation_dict(E.mean(axis=0)),
        "evolved_std": activation_dict(E.std(axis=0)),
        "quadriceps_share_natural": float(quadriceps_share(n)),
        "quadriceps_share_evolved": [float(s) for s in quadriceps_share(E)],
    }
