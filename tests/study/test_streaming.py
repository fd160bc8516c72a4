"""A run reads each recording once and holds no signal: the activations it combines from the
recording units' shares equal compute_activations over the recordings held at once, the shares it
keeps carry no feature curves, and its figures and OpenSim files are on disk, not in memory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from synergysim.emg.activations import compute_activations
from synergysim.emg.trials import Trial
from synergysim.study import stages
from synergysim.study.config import as_config


def test_run_activations_equal_the_whole_study_at_once(serial_run, small_study):
    result, out = serial_run
    study = small_study[0]
    trials = result.tables["trials"]
    recordings, given = [], {}
    config = as_config(None)
    for rel in sorted(trials["recording"].unique()):
        recording = stages.read_recording(study / rel, study, config["reading"])
        recording.source = rel
        recordings.append(recording)
        rows = trials[trials["recording"] == rel]
        given[rel] = [Trial(index=int(r.trial), start_s=r.start_s, end_s=r.end_s, centre_s=r.centre_s)
                      for r in rows.itertuples()]
    direct = compute_activations(recordings, trials=given).table
    run = result.tables["activations"]
    keys = ["recording", "trial", "muscle"]
    direct = direct.sort_values(keys, kind="mergesort").reset_index(drop=True)
    np.testing.assert_array_equal(run[keys].to_numpy(), direct[keys].to_numpy())
    np.testing.assert_allclose(run["feature"], direct["feature"], rtol=1e-12)
    np.testing.assert_allclose(run["activation"], direct["activation"], rtol=1e-12)
    assert result.extras["cutoff_hz"] == float(compute_activations(recordings, trials=given).cutoff_hz)


def test_run_holds_paths_not_bytes(serial_run):
    result, out = serial_run
    figures = result.extras["localisation_data"]  # each recording's figure data (report.figure_data)
    assert figures and all(isinstance(path, Path) and path.is_file() for path in figures.values())
    assert all(path.parent == out / "figures" / "localisation" for path in figures.values())
    files = result.extras["opensim_files"]
    assert len(files) == 2 * len(result.tables["trials"])
    assert all(isinstance(path, Path) and path.parent == out / "opensim" and path.stat().st_size > 0
               for path in files.values())


def test_light_activity_has_no_curves_and_full_one_is_in_the_cache(small_study):
    study = small_study[0]
    config = stages.recording_config(as_config(None))
    path = stages.find_recordings(study)[0]
    value = stages.recording_unit(str(path), str(study), config)
    activity = value["recordings"][0]["activity"]
    assert activity.curves and activity.localisation is None  # the unit's share: curves, no localisation
    light = stages.light_activity(activity)
    assert light.curves is None and activity.curves  # a copy: the cached value keeps its curves
    assert light.spectrum is activity.spectrum and light.trials == activity.trials


def test_a_recording_without_an_activations_muscle_fails_alone(tmp_path):
    """``[activations] muscles`` naming a muscle one recording lacks: that recording is a failure
    row (stage activations, the muscle named) and the others are analysed (exit 3)."""
    import pandas as pd

    from synergysim import run_study
    from synergysim.simulation import write_study

    study = tmp_path / "study"
    write_study(study, subjects=1, angles=(20, 60), trials=3, seed=5)
    lacking = next(study.rglob("*60deg.csv"))
    pd.read_csv(lacking).drop(columns=["TA"]).to_csv(lacking, index=False)
    config = {"activations": {"muscles": ["RF", "VL", "VM", "ST", "BF", "MG", "TA"]},
              "evolve": {"solver": "static-opt"}, "report": {"dpi": 30, "leg_picture": False}}
    result = run_study(study, config, progress="none")
    assert result.exit_code == 3
    [failure] = result.tables["failures"].to_dict(orient="records")
    assert failure["file"].endswith("60deg.csv") and failure["stage"] == "activations" and "TA" in failure["reason"]
    assert set(result.tables["activations"]["knee_angle_deg"]) == {20.0}
    assert len(result.tables["torques"]) == 3


def test_a_share_gone_from_the_cache_is_a_clear_error(tmp_path, monkeypatch):
    """The curves of a recording are read back from the unit cache; a cache that lost them (a
    folder cleaned during the run) is an InputError naming the recording, not a traceback."""
    from synergysim import run_study
    from synergysim.errors import InputError
    from synergysim.study.store import UnitCache
    from synergysim.simulation import write_study

    study = tmp_path / "study"
    write_study(study, subjects=1, angles=(20,), trials=3, seed=6)
    monkeypatch.setattr(UnitCache, "peek", lambda self, kind, key: UnitCache.MISSING)
    with pytest.raises(InputError) as error:
        run_study(study, {"evolve": {"solver": "static-opt"}}, out=tmp_path / "out", progress="none")
    assert error.value.source.endswith("20deg.csv") and "without --resume" in error.value.reason
