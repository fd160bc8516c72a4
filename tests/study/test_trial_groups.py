"""A recording's trials are computed in one call, their GA runs batched: each trial's rows are the
ones it gets alone, the batched GA is recorded in the comparison table, and pymoo's GA stays
available per run."""

from __future__ import annotations

import pandas as pd
import pytest

from synergysim.errors import InputError
from synergysim.study import stages
from synergysim.study.config import as_config, merge_config


def _payloads(serial_run, recording):
    activations = serial_run[0].tables["activations"]
    payloads = []
    for trial, part in activations[activations["recording"] == recording].groupby("trial"):
        payloads.append({"recording": recording, "subject": part["subject"].iloc[0],
                         "knee_angle_deg": float(part["knee_angle_deg"].iloc[0]), "position": part["position"].iloc[0],
                         "trial": int(trial), "activations": dict(zip(part["muscle"], part["activation"]))})
    return payloads


def _config(**evolve):
    config = merge_config(as_config(None), {"evolve": {"generations": 6, "population": 16, "runs": 2, **evolve}})
    return {k: config[k] for k in ("model", "torque", "evolve")}


def _rows(values, table):
    return pd.DataFrame([row for value in values for row in value[table]])


def test_a_recordings_trials_batched_together_equal_each_trial_alone(serial_run):
    recording = "Supine/60deg/p1/p1_60deg.csv"
    payloads = _payloads(serial_run, recording)
    assert len(payloads) == 3
    config = _config()
    together = stages.trials_unit(payloads, config)
    alone = [stages.trial_unit(payload, config) for payload in payloads]
    for table in ("torques", "evolved", "comparison"):
        pd.testing.assert_frame_equal(_rows(together, table), _rows(alone, table), check_exact=True)
    comparison = _rows(together, "comparison")
    assert comparison["batched"].all() and len(comparison) == 6  # 3 trials x 2 runs, each its own seed
    assert comparison["seed"].nunique() == 6
    assert (comparison["torque_error_pct"] < 5.0).all()


def test_pymoo_per_run_when_batched_is_off_or_the_solver_cannot_batch(serial_run):
    payload = _payloads(serial_run, "Supine/0deg/p2/p2_0deg.csv")[0]
    off = stages.trial_unit(payload, _config(batched=False))
    batched = stages.trial_unit(payload, _config())
    assert not any(row["batched"] for row in off["comparison"])
    assert off["comparison"][0]["seed"] == batched["comparison"][0]["seed"]
    assert off["comparison"][0]["evolved_torque_nm"] != batched["comparison"][0]["evolved_torque_nm"]  # another stream
    assert not stages.evolve_batched(_config(solver="cmaes")["evolve"])  # "auto": only the ga batches
    with pytest.raises(InputError, match=r"\[evolve\] batched"):
        stages.evolve_batched(_config(solver="cmaes", batched=True)["evolve"])


def test_batched_option_takes_auto_or_a_boolean():
    with pytest.raises(InputError, match="allowed values"):
        merge_config(as_config(None), {"evolve": {"batched": 1}})
    assert merge_config(as_config(None), {"evolve": {"batched": False}})["evolve"]["batched"] is False


def test_a_subjects_recordings_are_searched_together_with_each_trials_own_result(serial_run):
    from synergysim.study import pipeline

    activations = serial_run[0].tables["activations"]
    groups = pipeline.search_groups(activations)
    subject_of = dict(zip(activations["recording"], activations["subject"].astype(str)))
    assert set(groups) == set(subject_of)
    for group in set(groups.values()):  # one subject per group, RECORDINGS_PER_SEARCH at most
        members = [r for r, g in groups.items() if g == group]
        assert len({subject_of[r] for r in members}) == 1 and len(members) <= pipeline.RECORDINGS_PER_SEARCH
    for subject in set(subject_of.values()):  # a subject's recordings (4 or fewer here) share one group
        assert len({groups[r] for r, s in subject_of.items() if s == subject}) == 1
    recordings = sorted(r for r, s in subject_of.items() if s == subject_of["Supine/60deg/p1/p1_60deg.csv"])
    assert len(recordings) >= 2
    config = _config()
    payloads = [payload for recording in recordings[:2] for payload in _payloads(serial_run, recording)]
    together = stages.trials_unit(payloads, config)
    apart = [value for recording in recordings[:2] for value in stages.trials_unit(_payloads(serial_run, recording), config)]
    for table in ("torques", "evolved", "comparison"):
        pd.testing.assert_frame_equal(_rows(together, table), _rows(apart, table), check_exact=True)
