"""Normalisation of per-trial features to activations in [0, 1].

- The paper (Feldotto et al. 2022, Sec. 3.1.2: "Activity across muscles was normalized to that in
  RF"): every muscle's feature divided by an RF reference. Here the reference is one per subject
  (default: the RF feature of the subject's strongest trial over all angles), so a weak trial
  stays weak (the paper's Fig. 9), then clipped to [0, 1] for the simulation.
- The standard pipeline: each muscle divided by its own reference (the maximum over all the
  subject's trials, or a given MVC value), never per trial.
- ``scope="trial"`` (per-trial scaling: the most active muscle of each trial at 1) is available
  but never the default; it hides sub-maximal trials.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from synergysim.errors import InputError, check_option

SCOPES = ("subject", "recording", "trial")


def normalise_features(features: np.ndarray, reference, *, clip: bool = True) -> np.ndarray:
    """``features / reference`` (broadcast), clipped to [0, 1]; NaN where the reference is not > 0."""
    features = np.asarray(features, dtype=float)
    reference = np.asarray(reference, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(reference > 0, features / reference, np.nan)
    return np.clip(out, 0.0, 1.0) if clip else out


def normalise_table(table: pd.DataFrame, *, reference_muscle: str | None = "RF", scope: str = "subject",
                    mvc: dict | None = None, clip: bool = True, on_missing: str = "raise") -> pd.DataFrame:
    """Add an ``activation`` column (and ``reference``) to a long feature table.

    Parameters
    ----------
    table : DataFrame
        Columns ``recording``, ``subject``, ``trial``, ``muscle``, ``feature`` (NaN = unusable).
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
        Clip the activations to [0, 1].
    on_missing : {"raise", "nan"}, default="raise"
        When a subject's reference muscle is unusable everywhere (flat): raise InputError, or
        give that subject NaN activations (a batch goes on).
    """
    check_option("scope", scope, SCOPES)
    check_option("on_missing", on_missing, ("raise", "nan"))
    table = table.copy()
    if table.empty:
        table["reference"] = pd.Series(dtype=float)
        table["activation"] = pd.Series(dtype=float)
        return table
    subject_key = table["subject"].fillna("").astype(str)
    if mvc is not None:
        def lookup(row_subject, muscle):
            source = mvc.get(row_subject, mvc) if isinstance(mvc.get(row_subject), dict) else mvc
            key = reference_muscle or muscle
            if key not in source:
                whose = f" of subject {row_subject}" if row_subject else ""
                raise InputError("mvc", f"no MVC reference for {key}{whose}")
            return float(source[key])
        table["reference"] = [lookup(s, m) for s, m in zip(subject_key, table["muscle"])]
    elif scope == "trial":
        table["reference"] = table.groupby(["recording", "trial"])["feature"].transform("max")
    else:
        group = subject_key if scope == "subject" else table["recording"]
        if reference_muscle is not None:
            ref_rows = table["muscle"] == reference_muscle
            if not ref_rows.any():
                raise InputError("reference_muscle",
                                 f"{reference_muscle} was not recorded; normalise with reference_muscle=None")
            maxima = table.loc[ref_rows].groupby(group[ref_rows])["feature"].max()
            table["reference"] = group.map(maxima).astype(float)
            missing = sorted(set(group) - set(maxima.dropna().index))
            if missing and on_missing == "raise":
                raise InputError("reference_muscle",
                                 f"{reference_muscle} is unusable (flat or absent) for {', '.join(missing)}")
        else:
            table["reference"] = table.groupby([group, table["muscle"]])["feature"].transform("max")
    table["activation"] = normalise_features(table["feature"].to_numpy(), table["reference"].to_numpy(), clip=clip)
    return table
