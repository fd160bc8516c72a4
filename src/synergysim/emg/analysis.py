"""Analysis of an activation table: muscle-angle correlations, sub-maximal trials, matrices for NMF."""

from __future__ import annotations

import numpy as np
import pandas as pd

from synergysim.errors import InputError

#: The knee extensors (quadriceps) among the canonical muscles.
QUADRICEPS = ("RF", "VL", "VM")
#: Columns a per-trial torque table may carry, in order of preference.
TORQUE_COLUMNS = ("knee_torque_nm", "torque_nm", "muscle_torque_nm", "counter_torque_nm")


def _require_columns(table, columns, where="table"):
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise InputError(where, f"missing column(s) {', '.join(missing)} (have {', '.join(map(str, table.columns))})")


def muscle_angle_correlations(table: pd.DataFrame, *, value: str = "activation", method: str = "pearson",
                              pooled: bool = True) -> pd.DataFrame:
    """Correlation of each muscle's activation with the knee angle, per subject and pooled.

    The paper's Fig. 8 (Pearson; quadriceps negative, posterior muscles weak). Each trial is one
    observation. ``method`` "pearson" or "spearman" (scipy.stats).

    Returns
    -------
    DataFrame with columns subject (the subject id, or "pooled"), muscle, r, p, n; r and p are NaN
    when fewer than 3 observations or a constant column make them undefined.
    """
    from scipy import stats

    from synergysim.errors import check_option

    check_option("method", method, ("pearson", "spearman"))
    _require_columns(table, ["subject", "muscle", "knee_angle_deg", value])
    data = table.dropna(subset=[value, "knee_angle_deg"])
    groups = [(str(s), g) for s, g in data.groupby(data["subject"].fillna("").astype(str), sort=True)]
    if pooled:
        groups.append(("pooled", data))
    order = list(dict.fromkeys(table["muscle"]))
    rows = []
    for subject, group in groups:
        for muscle in order:
            part = group[group["muscle"] == muscle]
            x, y = part["knee_angle_deg"].to_numpy(float), part[value].to_numpy(float)
            r = p = np.nan
            if len(x) >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
                test = stats.pearsonr(x, y) if method == "pearson" else stats.spearmanr(x, y)
                r, p = float(test[0]), float(test[1])
            rows.append({"subject": subject, "muscle": muscle, "r": r, "p": p, "n": int(len(x))})
    return pd.DataFrame(rows, columns=["subject", "muscle", "r", "p", "n"])


def trial_scores(table: pd.DataFrame, *, value: str | None = None, muscles=QUADRICEPS) -> pd.DataFrame:
    """One score per trial: the mean of ``value`` over ``muscles`` (long activation table) or the
    trial's torque (a table with one row per trial and a torque column)."""
    keys = [c for c in ("recording", "subject", "knee_angle_deg", "position", "trial") if c in table.columns]
    _require_columns(table, ["subject", "knee_angle_deg", "trial"])
    if "muscle" in table.columns:
        value = value or "activation"
        _require_columns(table, [value])
        part = table[table["muscle"].isin(muscles)]
        if part.empty:
            raise InputError("muscles", f"none of {', '.join(muscles)} in the table")
        scores = part.groupby(keys, dropna=False, sort=False)[value].mean().rename("score").reset_index()
    else:
        if value is None:
            value = next((c for c in TORQUE_COLUMNS if c in table.columns), None)
            if value is None:
                raise InputError("table", f"no muscle column and no torque column ({', '.join(TORQUE_COLUMNS)})")
        _require_columns(table, [value])
        scores = table[keys + [value]].rename(columns={value: "score"})
    return scores


def flag_submaximal(table: pd.DataFrame, *, value: str | None = None, muscles=QUADRICEPS, ratio: float = 0.8,
                    min_trials: int = 3) -> pd.DataFrame:
    """Flag trials well below the subject's other trials at the same angle (and position).

    A trial is sub-maximal when its score (:func:`trial_scores`: mean quadriceps activation, or its
    torque) is below ``ratio`` times the median score of the *other* trials of the same subject,
    knee angle and position (the paper's Fig. 9: "the second 20 and 60 degree trials show below
    average muscular activation"). Groups of fewer than ``min_trials`` trials are not judged.

    Returns
    -------
    DataFrame: the trial keys, score, others_median, relative (score / others_median), submaximal.
    """
    if not 0 < ratio < 1:
        raise InputError("ratio", f"must lie between 0 and 1, got {ratio}")
    scores = trial_scores(table, value=value, muscles=muscles)
    group_keys = [c for c in ("subject", "knee_angle_deg", "position") if c in scores.columns]
    scores = scores.copy()
    scores["others_median"] = np.nan
    for _, group in scores.groupby(group_keys, dropna=False, sort=False):
        if len(group) < min_trials:
            continue
        values = group["score"].to_numpy(float)
        for position, index in enumerate(group.index):
            others = np.delete(values, position)
            scores.loc[index, "others_median"] = float(np.nanmedian(others))
    with np.errstate(divide="ignore", invalid="ignore"):
        scores["relative"] = scores["score"] / scores["others_median"]
    scores["submaximal"] = (scores["relative"] < ratio).fillna(False).astype(bool)
    return scores.reset_index(drop=True)


def activation_matrix(table: pd.DataFrame, *, value: str = "activation", muscles=None,
                      index=("recording", "trial"), subject=None, order: str = "table", sort: bool = False,
                      duplicates: str = "mean", dropna: bool = True) -> pd.DataFrame:
    """The long table as a wide matrix: one row per trial, one column per muscle (for NMF).

    Parameters
    ----------
    table : DataFrame
        Long activation table: the ``index`` columns, ``muscle`` and ``value`` (and ``subject``
        when ``subject`` is given).
    value : str, default="activation"
        The column that fills the matrix (activations in [0, 1]).
    muscles : sequence of str, optional
        These columns in this order (InputError if one has no value in the table); default: every
        muscle with at least one value, in the order ``order`` gives.
    index : sequence of str, default=("recording", "trial")
        The columns that name one row (a trial); rows whose key has a NaN are left out.
    subject : optional
        Only this subject's rows (``table["subject"] == subject``); default: every row.
    order : {"table", "canonical"}, default="table"
        Column order when ``muscles`` is not given: as first seen in the table, or the canonical
        muscles first in the order RF VL VM ST BF MG TA
        (:data:`synergysim.recording.CANONICAL_MUSCLES`), then the others sorted by name.
    sort : bool, default=False
        Rows sorted by ``index``; otherwise in the order first seen in the table.
    duplicates : {"mean", "first"}, default="mean"
        What one trial and muscle with several rows gets: their mean, or the first that is not NaN
        (NaN values are skipped either way).
    dropna : bool, default=True
        Drop the rows with any NaN (a flat channel, a muscle missing from a trial).

    Returns
    -------
    DataFrame indexed by ``index``, one column per muscle (columns named ``muscle``).

    Examples
    --------
    >>> table = pd.DataFrame({"recording": ["a", "a", "b", "b"], "trial": [1, 1, 1, 1],
    ...                       "muscle": ["TA", "RF", "TA", "RF"], "activation": [0.1, 0.9, 0.2, 0.8]})
    >>> activation_matrix(table, order="canonical").to_numpy().tolist()
    [[0.9, 0.1], [0.8, 0.2]]
    """
    from synergysim.errors import check_option
    from synergysim.recording import CANONICAL_MUSCLES

    check_option("order", order, ("table", "canonical"))
    check_option("duplicates", duplicates, ("mean", "first"))
    _require_columns(table, [*index, "muscle", value, *(["subject"] if subject is not None else [])])
    if subject is not None:
        table = table[table["subject"] == subject]
    wide = table.pivot_table(index=list(index), columns="muscle", values=value, aggfunc=duplicates, sort=False)
    if muscles is not None:
        columns = list(muscles)
        missing = [m for m in columns if m not in wide.columns]
        if missing:
            raise InputError("muscles", f"not in the table: {', '.join(map(str, missing))}")
    else:
        seen = [m for m in dict.fromkeys(table["muscle"]) if m in wide.columns]
        columns = seen if order == "table" else (
            [m for m in CANONICAL_MUSCLES if m in seen] + sorted(m for m in seen if m not in CANONICAL_MUSCLES))
    wide = wide[columns]
    if sort:
        wide = wide.sort_index()
    else:  # the groupby behind pivot_table orders each key column on its own: restore the rows' order
        seen = table[list(index)].drop_duplicates()
        keys = pd.MultiIndex.from_frame(seen) if len(index) > 1 else pd.Index(seen[index[0]])
        wide = wide.reindex(keys[keys.isin(wide.index)])
    return wide.dropna() if dropna else wide


def envelope_matrix(recording, *, trials=None, step_s: float = 0.02, normalise: bool = True,
                    **envelope_options) -> pd.DataFrame:
    """The linear envelopes of a Recording as a (time x muscles) matrix for NMF of the envelopes.

    Parameters
    ----------
    recording : Recording
    trials : list of Trial, optional
        Keep only the samples inside these trials (default: the whole recording).
    step_s : float, default=0.02
        Spacing of the rows (the 6 Hz envelope needs no more than 50 rows per second).
    normalise : bool, default=True
        Divide each muscle by its maximum (one reference for the whole recording).
    envelope_options
        Keywords for :func:`synergysim.emg.filters.linear_envelope` (band_hz, envelope_hz, order).

    Returns
    -------
    DataFrame indexed by time (s), one column per muscle; volts, or [0, 1] if normalised.
    """
    from synergysim.emg.filters import linear_envelope

    # the band-pass keeps its upper edge below Nyquist itself (synergysim.emg.filters.band_edges)
    envelope = linear_envelope(recording.emg, recording.rate_hz, **envelope_options)
    step = max(1, int(round(step_s * recording.rate_hz)))
    index = np.arange(0, recording.n_samples, step)
    if trials is not None:
        times = index / recording.rate_hz
        keep = np.zeros(len(index), bool)
        for trial in trials:
            keep |= (times >= trial.start_s) & (times <= trial.end_s)
        index = index[keep]
        if not len(index):
            raise InputError(recording.source, "no samples inside the given trials")
    values = envelope[:, index].T
    if normalise:
        peak = values.max(axis=0)
        values = values / np.where(peak > 0, peak, 1.0)
    return pd.DataFrame(values, columns=list(recording.muscles), index=pd.Index(index / recording.rate_hz, name="time_s"))
