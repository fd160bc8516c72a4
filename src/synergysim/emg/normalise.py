"""Normalisation of per-trial features to activations in [0, 1].

- The paper (Feldotto et al. 2022, Sec. 3.1.2: "Activity across muscles was normalized to that in
  RF"): every muscle's feature divided by an RF reference. Here the reference is one per subject
  (default: the RF feature of the subject's strongest trial over all angles), so a weak trial
  stays weak (the paper's Fig. 9), then clipped to [0, 1] for the simulation.
- The standard pipeline: each muscle divided by its own reference (the maximum over all the
  subject's trials, or a given MVC value), never per trial.
- ``scope="trial"`` (per-trial scaling: the most active muscle of each trial at 1) is available
  but never the default; it hides sub-maximal trials.

Ratios above 1. The paper's feature relative to RF can exceed 1 (a vastus more active than the
subject's strongest RF trial); the model takes activations in [0, 1] only. The table keeps the
``ratio`` (feature / reference, unclipped) beside the ``activation``, and says whether it was
``clipped``:

- ``clip=True`` (default, the paper's way): ``activation = min(ratio, 1)``, ``clipped = ratio > 1``;
  the number and share of clipped activations per muscle are reported (:func:`clipping_summary`).
- ``clip=False``: no ratio is cut. Within each normalisation group (the subject, or the recording,
  or the MVC's subject) whose largest ratio exceeds 1, every activation is divided by that largest
  ratio, so the strongest muscle-trial of the group is 1 and all ratios between muscles and trials
  are kept; ``rescale`` says by how much. Nothing is clipped.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synergysim.errors import InputError, check_option

SCOPES = ("subject", "recording", "trial")


def normalise_features(features: np.ndarray, reference, *, clip: bool = True) -> np.ndarray:
    """``features / reference`` (broadcast), clipped to [0, 1]; NaN where the reference is not > 0.

    Examples
    --------
    >>> normalise_features(np.array([0.5, 1.2, 0.0]), 1.0)
    array([0.5, 1. , 0. ])
    >>> normalise_features(np.array([0.5, 1.2]), 1.0, clip=False)
    array([0.5, 1.2])
    >>> normalise_features(np.array([1.0]), 0.0)
    array([nan])
    """
    features = np.asarray(features, dtype=float)
    reference = np.asarray(reference, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = np.where(reference > 0, features / reference, np.nan)
    return np.clip(out, 0.0, 1.0) if clip else out


def normalise_table(table: pd.DataFrame, *, reference_muscle: str | None = "RF", scope: str = "subject",
                    mvc: dict | None = None, clip: bool = True, on_missing: str = "raise") -> pd.DataFrame:
    """Add ``reference``, ``ratio``, ``activation``, ``clipped`` and ``rescale`` columns to a long feature table.

    Parameters
    ----------
    table : DataFrame
        Columns ``recording``, ``subject``, ``trial``, ``muscle``, ``feature`` (NaN = unusable). A
        row whose ``subject`` is missing is normalised with its recording alone (never pooled
        with other recordings that lack one).
    reference_muscle : str or None, default="RF"
        The paper's normalisation: all muscles relative to this muscle's reference. None: each
        muscle relative to its own reference (the standard pipeline).
    scope : {"subject", "recording", "trial"}, default="subject"
        Over which trials the reference (the maximum feature) is taken. "trial" scales each trial
        so its most active muscle is 1 (reference_muscle is then ignored).
    mvc : dict, optional
        Given references: ``{muscle: value}`` or ``{subject: {muscle: value}}`` (same unit as the
        feature, e.g. from an MVC recording); overrides ``scope``.
    clip : bool, default=True
        Ratios above 1: clip to 1 (``clipped`` True), or rescale their group (module docstring).
    on_missing : {"raise", "nan"}, default="raise"
        When a subject's reference muscle is unusable everywhere (flat): raise InputError, or
        give that subject NaN activations (a batch goes on).
    """
    check_option("scope", scope, SCOPES)
    check_option("on_missing", on_missing, ("raise", "nan"))
    table = table.copy()
    if table.empty:
        for column in ("reference", "ratio", "activation", "rescale"):
            table[column] = pd.Series(dtype=float)
        table["clipped"] = pd.Series(dtype=bool)
        return table
    subject_key = subject_groups(table)
    if mvc is not None:
        def lookup(row_subject, muscle):
            source = mvc.get(row_subject, mvc) if isinstance(mvc.get(row_subject), dict) else mvc
            key = reference_muscle or muscle
            if key not in source:
                whose = f" of subject {row_subject}" if row_subject else ""
                raise InputError("mvc", f"no MVC reference for {key}{whose}")
            return float(source[key])
        table["reference"] = [lookup(s, m) for s, m in zip(table["subject"].fillna("").astype(str), table["muscle"])]
        group = subject_key
    elif scope == "trial":
        table["reference"] = table.groupby(["recording", "trial"])["feature"].transform("max")
        group = table["recording"].astype(str) + "#" + table["trial"].astype(str)
    else:
        group = subject_key if scope == "subject" else table["recording"]
        if reference_muscle is not None:
            ref_rows = table["muscle"] == reference_muscle
            if not ref_rows.any():
                recorded = ", ".join(dict.fromkeys(table["muscle"]))
                raise InputError("reference_muscle",
                                 f"{reference_muscle} was not recorded (muscles: {recorded}); choose the reference "
                                 "muscle with reference_muscle= (--reference), e.g. a vastus, or None for each "
                                 "muscle its own")
            maxima = table.loc[ref_rows].groupby(group[ref_rows])["feature"].max()
            table["reference"] = group.map(maxima).astype(float)
            missing = sorted(set(group) - set(maxima.dropna().index))
            if missing and on_missing == "raise":
                raise InputError("reference_muscle",
                                 f"{reference_muscle} is unusable (flat or absent) for {', '.join(missing)}")
        else:
            table["reference"] = table.groupby([group, table["muscle"]])["feature"].transform("max")
    table["ratio"] = normalise_features(table["feature"].to_numpy(), table["reference"].to_numpy(), clip=False)
    ratio = table["ratio"].to_numpy()
    if clip:
        table["activation"] = np.clip(ratio, 0.0, 1.0)
        table["clipped"] = np.nan_to_num(ratio, nan=0.0) > 1.0
        table["rescale"] = 1.0
    else:
        largest = pd.Series(ratio, index=table.index).groupby(group).transform("max").to_numpy()
        rescale = np.where(np.nan_to_num(largest, nan=0.0) > 1.0, largest, 1.0)
        table["activation"] = np.clip(ratio / rescale, 0.0, 1.0)  # the lower bound only: features are >= 0
        table["clipped"] = False
        table["rescale"] = 1.0 / rescale
    return table


def subject_groups(table: pd.DataFrame) -> pd.Series:
    """The normalisation group of each row: its subject, or its recording when it has no subject."""
    subject = table["subject"]
    missing = subject.isna() | (subject.astype(str).str.strip() == "")
    return subject.astype(str).where(~missing, "(recording) " + table["recording"].astype(str))


def clipping_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per muscle: activations with a ratio, how many were clipped and their share, the largest
    ratio (columns muscle, n, n_clipped, share_clipped, max_ratio)."""
    rows = []
    for muscle, part in table.groupby("muscle", sort=False):
        ratios = part["ratio"].dropna()
        n_clipped = int(part["clipped"].sum())
        rows.append({"muscle": muscle, "n": int(len(ratios)), "n_clipped": n_clipped,
                     "share_clipped": n_clipped / len(ratios) if len(ratios) else 0.0,
                     "max_ratio": float(ratios.max()) if len(ratios) else float("nan")})
    return pd.DataFrame(rows, columns=["muscle", "n", "n_clipped", "share_clipped", "max_ratio"])
