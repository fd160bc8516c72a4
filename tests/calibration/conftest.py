"""A small synthetic study with a dynamometer (a hidden leg per subject, its truth known) and its
tables as a run computes them, shared by the calibration tests."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

#: An ordinary lab design per subject (issue 18: 4 angles x 5 trials), with short contractions and
#: rests so it is quick.
STUDY = dict(subjects=2, angles=(0, 30, 60, 90), trials=5, seed=11, rest_s=2.0, trial_s=1.5, with_torque=True)


@pytest.fixture(scope="session")
def torque_study(tmp_path_factory) -> tuple[Path, dict]:
    """(study folder, ground truth) of a synthetic study with Torque and Angle columns."""
    from synergysim.simulation import write_study

    folder = tmp_path_factory.mktemp("calibration") / "study"
    truth = write_study(folder, **STUDY)
    return folder, truth


def tables_of(folder: Path) -> dict[str, pd.DataFrame]:
    """A study folder's trials table (with the measured columns) and activation table, computed by
    the run's own units (read, localise, measure, activations by the paper's method)."""
    from synergysim.study import stages
    from synergysim.study.config import as_config

    config = as_config(None)
    recording_config = {**stages.recording_config(config), "report": {"dpi": 40}}
    trials, activities = {}, []
    for path in stages.find_recordings(folder):
        relative = path.relative_to(folder).as_posix()
        value = stages.recording_unit(str(path), str(folder), recording_config)
        assert "failure" not in value, value
        trials[relative] = value["trials"]
        activities.append(value["recordings"][0]["activity"])
    activations = stages.study_activations(activities, config)
    return {"trials": pd.DataFrame([row for rows in trials.values() for row in rows]), "activations": activations["table"]}


@pytest.fixture(scope="session")
def study_tables(torque_study) -> dict[str, pd.DataFrame]:
    """The tables of :func:`torque_study` (:func:`tables_of`)."""
    return tables_of(torque_study[0])


@pytest.fixture(scope="session")
def knee():
    from synergysim.model import build_knee_model

    return build_knee_model()


@pytest.fixture(scope="session")
def tables_for():
    """:func:`tables_of`, for tests that write studies of their own."""
    return tables_of
