"""Natural vs evolved for every trial of an activation table (the paper's per-trial comparison).

The input is the long table of :func:`synergysim.emg.compute_activations` (``.table``): columns
``recording``, ``subject``, ``knee_angle_deg``, ``position``, ``trial``, ``muscle``,
``activation`` (in [0, 1]); one natural pattern per trial. Each pattern's own torque at its angle
is the target; the chosen solver evolves patterns for it, once per seed.
"""

from __future__ import annotations

import numpy as np

from synergysim.errors import InputError
from synergysim.evolve.compare import compare_patterns
from synergysim.evolve.objective import KneeTorqueFunction
from synergysim.evolve.search import evolve_activations
from synergysim.recording import CANONICAL_MUSCLES

TRIAL_KEYS = ("recording", "subject", "knee_angle_deg", "position", "trial")


def natural_patterns(table):
    """One row per trial, the 7 muscles as columns (CANONICAL_MUSCLES order; missing muscles 0).

    Raises :class:`InputError` if ``table`` lacks the columns, or an activation is outside [0, 1].
    """
    needed = {"knee_angle_deg", "trial", "muscle", "activation"}
    missing = needed - set(table.columns)
    if missing:
        raise InputError("activations table", f"missing column(s): {', '.join(sorted(missing))}")
    keys = [k for k in TRIAL_KEYS if k in table.columns]
    values = table["activation"].to_numpy(dtype=float)
    if not np.all(np.isfinite(values)) or values.min() < 0 or values.max() > 1:
        raise InputError("activations table", "activations must be in [0, 1]")
    known = table[table["muscle"].isin(CANONICAL_MUSCLES)]
    wide = known.groupby(keys + ["muscle"], dropna=False, sort=True)["activation"].mean().unstack("muscle")
    wide = wide.reindex(columns=list(CANONICAL_MUSCLES)).fillna(0.0)
    wide.columns.name = None
    return wide.reset_index()


def evolve_trials(table, torque_function: KneeTorqueFunction, *, solver: str = "ga", seeds=(1,), **options):
    """Evolve patterns for every trial's natural torque and compare them with the natural one.

    Parameters
    ----------
    table : pandas.DataFrame
        Long activation table (see the module docstring).
    torque_function : KneeTorqueFunction
    solver : str, default="ga"
    seeds : iterable of int, default=(1,)
        One evolved pattern per seed and trial (the distribution of evolved solutions).
    **options
        Passed to :func:`evolve_activations` (``evaluator``, ``generations``, ``population``, ...).

    Returns
    -------
    pandas.DataFrame
        One row per trial and seed: the trial keys, ``seed``, ``solver``, ``natural_torque_nm``,
        ``evolved_torque_nm``, ``torque_error``, ``resting_angle_deg``, ``fitness``, ``cosine``,
        ``pearson_r``, ``mean_absolute_difference``, ``quadriceps_share_natural``,
        ``quadriceps_share_evolved``, ``natural_<M>``, ``evolved_<M>``, ``difference_<M>`` per
        muscle, and ``error`` (why a trial could not be evolved, else None).
    """
    import pandas as pd

    patterns = natural_patterns(table)
    keys = [k for k in TRIAL_KEYS if k in patterns.columns]
    rows = []
    for _, trial in patterns.iterrows():
        natural = trial[list(CANONICAL_MUSCLES)].to_numpy(dtype=float)
        base = {k: trial[k] for k in keys}
        for seed in seeds:
            row = {**base, "seed": int(seed), "solver": solver, "error": None}
            try:
                result = evolve_activations(
                    torque_function, angle_deg=float(trial["knee_angle_deg"]), natural_activations=natural, solver=solver, seed=int(seed), **options
                )
            except InputError as error:
                row["error"] = str(error)
                rows.append(row)
                continue
            comparison = compare_patterns(natural, result.activations, natural_torque_nm=result.target.target_torque_nm, evolved_torque_nm=result.knee_torque_nm)
            row.update(
                natural_torque_nm=result.target.target_torque_nm,
                evolved_torque_nm=result.knee_torque_nm,
                torque_error=result.torque_error,
                resting_angle_deg=result.resting_angle_deg,
                fitness=result.fitness,
                cosine=comparison["cosine"],
                pearson_r=comparison["pearson_r"],
                mean_absolute_difference=comparison["mean_absolute_difference"],
                quadriceps_share_natural=comparison["quadriceps_share"]["natural"],
                quadriceps_share_evolved=comparison["quadriceps_share"]["evolved"],
            )
            for m in CANONICAL_MUSCLES:
                row[f"natural_{m}"] = comparison["natural"][m]
                row[f"evolved_{m}"] = comparison["evolved"][m]
                row[f"difference_{m}"] = comparison["difference"][m]
            rows.append(row)
    return pd.DataFrame(rows)
