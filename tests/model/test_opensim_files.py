"""OpenSim files out: the controls ``.sto`` and the posture ``.mot`` of a torque evaluation.

Known answer: a forward simulation in OpenSim, driven only by the written controls file and posed
only from the written motion file (knee locked: isometric), gives back the static knee torque of
:func:`synergysim.protocol.isometric_knee_torque` for the same activations. The files are the
bytes OpenSim's own ``Storage.printToFile`` writes for the same columns (synergysim formats them
itself, without a scratch file).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from synergysim.errors import InputError
from synergysim.model._opensim import opensim_module
from synergysim.model.opensim_files import trial_file_bytes, write_controls_sto, write_coordinates_mot, write_trial_files
from synergysim.protocol import isometric_knee_torque

PATTERN = {"RF": 1.0, "VL": 0.8, "VM": 0.9, "ST": 0.1, "BF": 0.1, "MG": 0.0, "TA": 0.0}
ANGLE_DEG = 60.0


@pytest.fixture(scope="module")
def trial(knee_model, tmp_path_factory):
    folder = tmp_path_factory.mktemp("trial")
    activations = knee_model.model_activations(PATTERN)
    files = write_trial_files(knee_model, ANGLE_DEG, activations, folder, "rf_vasti_60")
    return files, activations


def _column(storage, label):
    osim = opensim_module()
    values = osim.ArrayDouble()
    storage.getDataColumn(label, values)
    return [values.get(i) for i in range(values.getSize())]


def test_controls_file_reads_back_with_opensims_readers(knee_model, trial):
    files, activations = trial
    osim = opensim_module()
    path = files["controls"]
    assert path.name == "rf_vasti_60_controls.sto" and path.is_file()
    header = path.read_text().split("endheader")[0].splitlines()
    assert header[1:] == ["version=1", "nRows=2", f"nColumns={1 + 14}", "inDegrees=no"]  # time, 14 muscles

    storage = osim.Storage(str(path))
    labels = storage.getColumnLabels()
    model_muscles = list(knee_model.model_muscles)
    assert [labels.get(i) for i in range(labels.getSize())] == ["time", *model_muscles]
    assert storage.getSize() == 2 and not storage.isInDegrees()
    assert (storage.getFirstTime(), storage.getLastTime()) == (0.0, 1.0)
    for name in model_muscles:
        assert _column(storage, name) == pytest.approx([activations.get(name, 0.0)] * 2, abs=1e-8)

    table = osim.TimeSeriesTable(str(path))
    assert list(table.getColumnLabels()) == model_muscles
    assert table.getTableMetaDataAsString("inDegrees") == "no"
    assert list(table.getIndependentColumn()) == [0.0, 1.0]
    row = table.getRowAtIndex(1)
    assert [row[i] for i in range(row.size())] == pytest.approx([activations[m] for m in model_muscles], abs=1e-8)


def test_motion_file_holds_the_knee_in_degrees_with_the_models_sign(knee_model, trial):
    files, _ = trial
    osim = opensim_module()
    path = files["motion"]
    assert path.name == "rf_vasti_60_coordinates.mot"
    storage = osim.Storage(str(path))
    assert storage.isInDegrees()
    labels = storage.getColumnLabels()
    assert [labels.get(i) for i in range(labels.getSize())] == ["time", "knee_angle_r", "hip_flexion_r",
                                                                "ankle_angle_r"]
    # built model: knee_angle_r is negative in flexion
    assert _column(storage, "knee_angle_r") == pytest.approx([-ANGLE_DEG] * 2, abs=1e-8)
    assert _column(storage, "hip_flexion_r") == pytest.approx([knee_model.hip_flexion_deg] * 2, abs=1e-8)
    assert _column(storage, "ankle_angle_r") == pytest.approx([knee_model.ankle_deg] * 2, abs=1e-8)
    table = osim.TimeSeriesTable(str(path))
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    # OpenSim's own conversion of the motion file gives the coordinate value synergysim uses
    knee_model.osim_model.getSimbodyEngine().convertDegreesToRadians(storage)
    assert _column(storage, "knee_angle_r")[0] == pytest.approx(knee_model.coordinate_value(ANGLE_DEG), abs=1e-9)


def test_forward_simulation_driven_by_the_files_gives_the_static_torque(knee_model, trial, tmp_path):
    """Isometric forward simulation (0.4 s) from the files alone vs. the static equilibrium torque."""
    files, activations = trial
    osim = opensim_module()
    model = osim.Model(str(knee_model.export(tmp_path / "knee.osim")))
    model.addController(osim.PrescribedController(str(files["controls"])))
    state = model.initSystem()

    # pose from the motion file (degrees -> radians by OpenSim), knee locked: isometric
    motion = osim.Storage(str(files["motion"]))
    model.getSimbodyEngine().convertDegreesToRadians(motion)
    coordinates = model.getCoordinateSet()
    labels = motion.getColumnLabels()
    for i in range(1, labels.getSize()):
        coordinate = coordinates.get(labels.get(i))
        coordinate.setLocked(state, False)
        coordinate.setValue(state, _column(motion, labels.get(i))[0])
        coordinate.setLocked(state, True)
    state.updU().setToZero()

    # start at the controls (activation dynamics then keep them) with the muscles in equilibrium
    muscles = model.getMuscles()
    for i in range(muscles.getSize()):
        muscles.get(i).setActivation(state, activations.get(muscles.get(i).getName(), 0.0))
    model.equilibrateMuscles(state)

    manager = osim.Manager(model)
    manager.initialize(state)
    end = manager.integrate(0.4)
    assert end.getTime() == pytest.approx(0.4)

    knee = coordinates.get(knee_model.knee_coordinate)
    assert knee.getValue(end) == pytest.approx(knee_model.coordinate_value(ANGLE_DEG), abs=1e-9)
    model.realizeDynamics(end)
    controls = model.getControls(end)
    for i in range(muscles.getSize()):
        muscle = muscles.get(i)
        target = activations.get(muscle.getName(), 0.0)
        assert controls.get(i) == pytest.approx(target, abs=1e-6)
        assert muscle.getActivation(end) == pytest.approx(max(target, 0.01), abs=1e-4)  # Thelen's floor
    extension = -knee_model.flexion_sign
    simulated = sum(extension * muscles.get(i).computeMomentArm(end, knee) * muscles.get(i).getTendonForce(end)
                    for i in range(muscles.getSize()))

    static = isometric_knee_torque(knee_model, ANGLE_DEG, PATTERN).knee_torque_nm
    assert static > 50.0
    assert simulated == pytest.approx(static, rel=0.03)


def test_forward_tool_reads_the_controls_file(knee_model, trial, tmp_path):
    """OpenSim's Forward tool, set up from an XML file as the GUI does, applies the written controls."""
    files, activations = trial
    osim = opensim_module()
    setup = osim.ForwardTool()
    setup.setName("forward")
    setup.setModelFilename(str(knee_model.export(tmp_path / "knee.osim")))
    setup.setControlsFileName(str(files["controls"]))
    setup.setInitialTime(0.0)
    setup.setFinalTime(0.02)
    setup.setResultsDir(str(tmp_path / "results"))
    setup.printToXML(str(tmp_path / "forward_setup.xml"))
    tool = osim.ForwardTool(str(tmp_path / "forward_setup.xml"))
    assert tool.run()
    recorded = osim.TimeSeriesTable(str(tmp_path / "results" / "forward_controls.sto"))
    row = recorded.getRowAtIndex(recorded.getNumRows() - 1)
    labels = list(recorded.getColumnLabels())
    assert [row[i] for i in range(row.size())] == pytest.approx([activations.get(m, 0.0) for m in labels], abs=1e-8)


@pytest.mark.parametrize("bad", [float("nan"), 1.5, -0.1, "lots"])
def test_bad_activation_names_the_muscle_and_leaves_no_file(tmp_path, bad):
    target = tmp_path / "controls.sto"
    with pytest.raises(InputError, match="vas_lat_r"):
        write_controls_sto(target, {"rect_fem_r": 0.5, "vas_lat_r": bad})
    assert list(tmp_path.iterdir()) == []


def test_bad_activation_keeps_the_previous_file(tmp_path):
    target = write_controls_sto(tmp_path / "controls.sto", {"rect_fem_r": 0.5})
    before = target.read_bytes()
    with pytest.raises(InputError, match="rect_fem_r"):
        write_controls_sto(target, {"rect_fem_r": math.inf})
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["controls.sto"]


def test_other_bad_inputs(knee_model, tmp_path):
    with pytest.raises(InputError, match="duration_s"):
        write_controls_sto(tmp_path / "c.sto", {"rect_fem_r": 0.5}, duration_s=0)
    with pytest.raises(InputError, match="no muscles"):
        write_controls_sto(tmp_path / "c.sto", {})
    with pytest.raises(InputError, match="without spaces"):
        write_controls_sto(tmp_path / "c.sto", {"rect fem": 0.5})
    with pytest.raises(InputError, match="knee_angle_r"):
        write_coordinates_mot(tmp_path / "m.mot", {"knee_angle_r": float("nan")})
    with pytest.raises(InputError, match="'RF' is not a muscle of the model"):
        write_trial_files(knee_model, 30, {"RF": 1.0}, tmp_path, "t")
    with pytest.raises(InputError, match="stem"):
        write_trial_files(knee_model, 30, {}, tmp_path, "../t")
    with pytest.raises(InputError):
        write_trial_files(knee_model, 200, {}, tmp_path, "t")
    assert list(tmp_path.iterdir()) == []


def test_motion_file_duration_and_values(tmp_path):
    osim = opensim_module()
    osim.IO.SetPrecision(3)  # a global another OpenSim tool may have left changed
    try:
        path = write_coordinates_mot(tmp_path / "pose.mot", {"knee_angle_r": -45.123456}, duration_s=0.25)
    finally:
        osim.IO.SetPrecision(8)
    assert "-45.12345600" in path.read_text()
    path = write_coordinates_mot(tmp_path / "pose.mot", {"knee_angle_r": -45.5, "hip_flexion_r": 10.0},
                                 duration_s=0.25)
    storage = osim.Storage(str(path))
    assert storage.isInDegrees() and (storage.getFirstTime(), storage.getLastTime()) == (0.0, 0.25)
    assert _column(storage, "knee_angle_r") == pytest.approx([-45.5, -45.5])


def test_user_model_trial_files_cover_every_muscle_and_the_held_joints(variant_model, tmp_path):
    """A user model (the knee standing, as a full-body model does, tests/model/variants.py): one
    column per model muscle, a controller OpenSim connects to all of them, and the knee/hip/ankle
    coordinates in the motion file."""
    osim = opensim_module()
    user_model = variant_model("standing")
    activations = user_model.model_activations(PATTERN)
    files = write_trial_files(user_model, ANGLE_DEG, activations, tmp_path, "standing")
    table = osim.TimeSeriesTable(str(files["controls"]))
    assert list(table.getColumnLabels()) == list(user_model.model_muscles)
    model = osim.Model(str(user_model.export(tmp_path / "standing.osim")))
    controller = osim.PrescribedController(str(files["controls"]))
    model.addController(controller)
    state = model.initSystem()
    model.realizeVelocity(state)
    controls, actuators = model.getControls(state), model.getActuators()
    applied = {actuators.get(i).getName(): controls.get(i) for i in range(actuators.getSize())}
    assert applied == pytest.approx({m: activations.get(m, 0.0) for m in user_model.model_muscles}, abs=1e-8)

    motion = osim.Storage(str(files["motion"]))
    labels = motion.getColumnLabels()
    assert [labels.get(i) for i in range(labels.getSize())] == ["time", "knee_angle_r", "hip_flexion_r",
                                                                "ankle_angle_r"]
    assert _column(motion, "knee_angle_r")[0] == pytest.approx(
        math.degrees(user_model.coordinate_value(ANGLE_DEG)), abs=1e-8)


def _printed_by_opensim(path, name, columns, *, duration_s, in_degrees) -> bytes:
    """What OpenSim's ``Storage`` prints for constant ``columns`` at t = 0 and ``duration_s``
    (its default output precision, 8 decimals), by the OpenSim API alone."""
    osim = opensim_module()
    storage = osim.Storage()
    storage.setName(name)
    labels, row = osim.ArrayStr(), osim.ArrayDouble()
    labels.append("time")
    for label, value in columns.items():
        labels.append(label)
        row.append(float(value))
    storage.setColumnLabels(labels)
    storage.append(0.0, row)
    storage.append(float(duration_s), row)
    storage.setInDegrees(in_degrees)
    previous = osim.IO.GetPrecision()
    osim.IO.SetPrecision(8)
    try:
        assert storage.printToFile(str(path), "w")
    finally:
        osim.IO.SetPrecision(previous)
    return path.read_bytes()


#: Values whose printing could go wrong: signed zeros and values that round to them, ties and
#: near-ties at the 8th decimal, the angle limits, large magnitudes that widen the column.
EDGE_VALUES = [0.0, -0.0, 1.0, 0.5, 1e-9, -1e-9, 5e-9, -5e-9, 0.123456785, 0.123456775, 2.5e-8, 0.999999995,
               -45.123456, 179.99999999, -179.999999995, 1e6 + 0.1, -123456789.123456789, 1e15 / 3, 0.1 + 0.2]


@pytest.mark.parametrize("duration_s", [1.0, 0.25, 1e-3, 10 / 3, 100.0])
def test_files_are_the_bytes_opensims_storage_prints(tmp_path, duration_s):
    rng = np.random.default_rng(7)
    coordinates = {f"q{i}": value for i, value in enumerate(EDGE_VALUES + list(rng.uniform(-200, 200, 40)))}
    written = write_coordinates_mot(tmp_path / "mine.mot", coordinates, duration_s=duration_s)
    assert written.read_bytes() == _printed_by_opensim(tmp_path / "opensim.mot", "Coordinates", coordinates,
                                                       duration_s=duration_s, in_degrees=True)
    activations = {f"m{i}": value for i, value in enumerate([0.0, 1.0, 0.5, 0.123456785, 5e-9, 0.01]
                                                            + list(rng.uniform(0, 1, 40)))}
    written = write_controls_sto(tmp_path / "mine.sto", activations, duration_s=duration_s)
    assert written.read_bytes() == _printed_by_opensim(tmp_path / "opensim.sto", "Controls", activations,
                                                       duration_s=duration_s, in_degrees=False)


@pytest.mark.parametrize("angle", [0.0, 20.0, 60.0, 90.0, 33.3333333333])
def test_trial_files_are_opensims_for_the_models_muscles_and_coordinates(knee_model, tmp_path, angle):
    rng = np.random.default_rng(int(angle * 1000))
    activations = knee_model.model_activations(dict(zip(PATTERN, rng.uniform(0, 1, len(PATTERN)))))
    files = trial_file_bytes(knee_model, angle, activations)
    written = write_trial_files(knee_model, angle, activations, tmp_path, "t")
    assert {ending: (tmp_path / f"t_{ending}").read_bytes() for ending in files} == files
    controls = {name: activations.get(name, 0.0) for name in knee_model.model_muscles}
    assert files["controls.sto"] == _printed_by_opensim(tmp_path / "o.sto", "Controls", controls, duration_s=1.0,
                                                        in_degrees=False)
    coordinates = {"knee_angle_r": math.degrees(knee_model.coordinate_value(angle)),
                   "hip_flexion_r": knee_model.hip_flexion_deg, "ankle_angle_r": knee_model.ankle_deg}
    assert files["coordinates.mot"] == _printed_by_opensim(tmp_path / "o.mot", "Coordinates", coordinates,
                                                           duration_s=1.0, in_degrees=True)
    assert set(written) == {"controls", "motion"}


def test_durable_files_are_fsynced_before_they_replace_the_old_ones(knee_model, tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    activations = knee_model.model_activations(PATTERN)
    write_trial_files(knee_model, ANGLE_DEG, activations, tmp_path, "durable")
    assert len(synced) == 2
    write_trial_files(knee_model, ANGLE_DEG, activations, tmp_path, "fast", durable=False)
    assert len(synced) == 2
    assert ((tmp_path / "fast_controls.sto").read_bytes() == (tmp_path / "durable_controls.sto").read_bytes()
            == trial_file_bytes(knee_model, ANGLE_DEG, activations)["controls.sto"])
