"""activation_matrix: the long activation table as trials x muscles, its order, NaN rows and
duplicates exactly; the study's options give the study's matrix of before issue 13."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergysim.emg import activation_matrix
from synergysim.errors import InputError
from synergysim.recording import CANONICAL_MUSCLES


def long_table(rows):
    """(recording, trial, subject, muscle, activation) tuples as a long activation table."""
    return pd.DataFrame(rows, columns=["recording", "trial", "subject", "muscle", "activation"])


TABLE = long_table([
    ("b.csv", 2, "p2", "TA", 0.12), ("b.csv", 2, "p2", "X2", 0.50), ("b.csv", 2, "p2", "RF", 0.92),
    ("b.csv", 1, "p2", "TA", 0.11), ("b.csv", 1, "p2", "RF", 0.91), ("b.csv", 1, "p2", "X2", 0.40),
    ("a.csv", 1, "p1", "X1", 0.30), ("a.csv", 1, "p1", "RF", 0.81), ("a.csv", 1, "p1", "TA", np.nan),
    ("a.csv", 2, "p1", "RF", 0.82), ("a.csv", 2, "p1", "TA", 0.02), ("a.csv", 2, "p1", "X1", 0.35),
    ("a.csv", 2, "p1", "X2", 0.45),
])


def test_default_keeps_the_table_order_and_drops_nan_rows():
    matrix = activation_matrix(TABLE)
    assert matrix.columns.tolist() == ["TA", "X2", "RF", "X1"]
    # b.csv trials have no X1, a.csv 1 has a NaN TA and no X2: only a.csv 2 is complete
    assert matrix.index.tolist() == [("a.csv", 2)]
    assert matrix.to_numpy().tolist() == [[0.02, 0.45, 0.82, 0.35]]


def test_nan_rows_kept_on_request_in_first_seen_order():
    matrix = activation_matrix(TABLE, dropna=False)
    assert matrix.index.tolist() == [("b.csv", 2), ("b.csv", 1), ("a.csv", 1), ("a.csv", 2)]
    assert np.isnan(matrix.loc[("a.csv", 1), "TA"]) and np.isnan(matrix.loc[("b.csv", 1), "X1"])


def test_canonical_order_then_the_others_by_name_and_sorted_rows():
    matrix = activation_matrix(TABLE, order="canonical", sort=True, dropna=False)
    assert matrix.columns.tolist() == ["RF", "TA", "X1", "X2"]
    assert matrix.index.tolist() == [("a.csv", 1), ("a.csv", 2), ("b.csv", 1), ("b.csv", 2)]


def test_given_muscles_select_and_order_the_columns():
    matrix = activation_matrix(TABLE, muscles=["RF", "TA"])
    assert matrix.columns.tolist() == ["RF", "TA"]
    assert matrix.index.tolist() == [("b.csv", 2), ("b.csv", 1), ("a.csv", 2)]
    with pytest.raises(InputError, match="not in the table: VL"):
        activation_matrix(TABLE, muscles=["RF", "VL"])


def test_one_subject():
    matrix = activation_matrix(TABLE, subject="p2")
    assert matrix.index.tolist() == [("b.csv", 2), ("b.csv", 1)] and matrix.columns.tolist() == ["TA", "X2", "RF"]
    with pytest.raises(InputError, match="subject"):
        activation_matrix(TABLE.drop(columns="subject"), subject="p2")


def test_duplicates_mean_or_first_skipping_nan():
    table = long_table([("a.csv", 1, "p1", "RF", np.nan), ("a.csv", 1, "p1", "RF", 0.6),
                        ("a.csv", 1, "p1", "RF", 0.8), ("a.csv", 1, "p1", "TA", 0.1)])
    assert activation_matrix(table).loc[("a.csv", 1), "RF"] == pytest.approx(0.7)
    assert activation_matrix(table, duplicates="first").loc[("a.csv", 1), "RF"] == 0.6


def test_a_muscle_without_any_value_is_left_out():
    table = long_table([("a.csv", 1, "p1", "RF", 0.9), ("a.csv", 1, "p1", "TA", np.nan),
                        ("a.csv", 2, "p1", "RF", 0.8), ("a.csv", 2, "p1", "TA", np.nan)])
    assert activation_matrix(table).columns.tolist() == ["RF"]


@pytest.mark.parametrize("options, name", [({"order": "alphabetical"}, "order"), ({"duplicates": "max"}, "duplicates")])
def test_options_are_checked(options, name):
    with pytest.raises(InputError, match=f"{name}.*allowed values"):
        activation_matrix(TABLE, **options)


def todays_study_matrix(activations, *, subject=None):
    """The study's activation matrix before issue 13 (study/stages.py), the reference."""
    table = activations if subject is None else activations[activations["subject"] == subject]
    wide = table.pivot_table(index=["recording", "trial"], columns="muscle", values="activation", aggfunc="first")
    muscles = [m for m in CANONICAL_MUSCLES if m in wide.columns] + [m for m in wide.columns if m not in CANONICAL_MUSCLES]
    return wide[muscles].sort_index()


@pytest.mark.parametrize("subject", [None, "p1", "p2", "p3"])
def test_the_study_options_give_the_study_matrix(subject):
    rng = np.random.default_rng(3)
    rows = [(f"{s}_{angle}.csv", trial, s, muscle, float(rng.random()))
            for s in ("p1", "p2", "p3") for angle in (90, 0, 20) for trial in (3, 1, 2)
            for muscle in ("TA", "ZZ", "RF", "AB", "VL", "MG")]
    table = long_table(rows).sample(frac=1.0, random_state=1)
    table.loc[table.index[:3], "activation"] = np.nan  # a few flat channels
    table = pd.concat([table, table.iloc[5:9].assign(activation=0.5)])  # and a few duplicated rows
    expected = todays_study_matrix(table, subject=subject).dropna()
    matrix = activation_matrix(table, subject=subject, order="canonical", sort=True, duplicates="first")
    pd.testing.assert_frame_equal(matrix, expected)
    assert matrix.columns.tolist() == ["RF", "VL", "MG", "TA", "AB", "ZZ"]
