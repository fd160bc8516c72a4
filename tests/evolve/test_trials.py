"""Per-trial natural vs evolved from a long activation table (as compute_activations gives)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergysim.errors import InputError
from synergysim.evolve import cosine_similarity, evolve_trials, natural_patterns
from synergysim.recording import CANONICAL_MUSCLES


def _table(patterns):
    rows = []
    for (subject, angle, trial), pattern in patterns.items():
        for muscle, value in zip(CANONICAL_MUSCLES, pattern):
            if value is None:
                continue
            rows.append({"recording": f"{subject}_{angle}.csv", "subject": subject, "knee_angle_deg": angle, "position": "Supine", "trial": trial, "muscle": muscle, "feature": "fwa", "activation": value})
    return pd.DataFrame(rows)


def test_natural_patterns_pivot_with_missing_muscles_as_zero():
    table = _table({("p1", 60.0, 1): [0.8, 1.0, 0.7, 0.1, 0.2, 0.1, None], ("p1", 60.0, 2): [0.6, 0.9, 0.5, 0.2, 0.1, 0.0, 0.1]})
    wide = natural_patterns(table)
    assert list(wide.columns[-7:]) == list(CANONICAL_MUSCLES)
    assert len(wide) == 2
    assert wide.loc[wide.trial == 1, "TA"].item() == 0.0
    assert wide.loc[wide.trial == 2, "VL"].item() == 0.9
    with pytest.raises(InputError, match="missing column"):
        natural_patterns(table.drop(columns="muscle"))


def test_evolve_trials_compares_every_trial_and_seed(knee):
    patterns = {("p1", 60.0, 1): [0.8, 1.0, 0.7, 0.1, 0.2, 0.1, 0.05], ("p1", 20.0, 1): [1.0, 0.9, 0.9, 0.05, 0.1, 0.1, 0.0]}
    out = evolve_trials(_table(patterns), knee, seeds=(1, 2), generations=12, population=30)
    assert len(out) == 4 and out["error"].isna().all()
    assert (out["torque_error"] < 0.02).all()
    for _, row in out.iterrows():
        natural = np.array([row[f"natural_{m}"] for m in CANONICAL_MUSCLES])
        evolved = np.array([row[f"evolved_{m}"] for m in CANONICAL_MUSCLES])
        assert row["natural_torque_nm"] == pytest.approx(float(knee.muscle_torque(row["knee_angle_deg"], natural)))
        assert row["cosine"] == pytest.approx(cosine_similarity(natural, evolved))
        assert row["difference_VL"] == pytest.approx(evolved[1] - natural[1])
    assert set(out["seed"]) == {1, 2}


def test_a_trial_that_cannot_be_evolved_is_recorded_not_raised(knee):
    out = evolve_trials(_table({("p1", 150.0, 1): [0.8, 1.0, 0.7, 0.1, 0.2, 0.1, 0.05]}), knee, generations=2, population=6)
    assert "outside the model's range" in out["error"].item()
