"""Known values round trip through each format: files written here (ezc3d, pyedflib, text) and read back."""

from __future__ import annotations

import numpy as np
import pytest

from io_files import EDF_SAMPLES, N_SAMPLES, RATE_HZ, known_emg, write_c3d, write_edf, write_leeds_csv
from synergysim import CANONICAL_MUSCLES, InputError
from synergysim.io import read


# --- Leeds CSV ---------------------------------------------------------------------------------

def test_leeds_csv_round_trips_volts_rate_and_the_condition_in_the_file_name(leeds_file):
    recording = read(leeds_file)
    assert recording.format == "leeds-csv"
    assert recording.muscles == CANONICAL_MUSCLES
    assert recording.rate_hz == pytest.approx(RATE_HZ, rel=1e-6)
    np.testing.assert_allclose(recording.emg, known_emg(7), atol=1e-12)
    assert (recording.subject, recording.knee_angle_deg) == ("p2", 60.0)


def test_leeds_csv_rate_comes_from_the_times_column(tmp_path):
    path = write_leeds_csv(tmp_path / "p1_20deg.csv", emg=known_emg(7, rate_hz=1923.0769), rate_hz=1923.0769)
    recording = read(path)
    # Times are written with 6 decimals (1 us), so the rate is known to about 1e-6 relative
    assert recording.rate_hz == pytest.approx(1923.0769, rel=1e-5)


def test_leeds_csv_unit_option_converts_millivolts(tmp_path):
    path = write_leeds_csv(tmp_path / "p1_0deg.csv", scale=1e3)  # the file in mV
    recording = read(path, unit="mV")
    np.testing.assert_allclose(recording.emg, known_emg(7), atol=1e-12)
    assert recording.metadata["emg_unit_in_file"] == "mV"


def test_leeds_csv_with_unusual_but_known_names_gets_canonical_names(tmp_path):
    path = write_leeds_csv(tmp_path / "p1_90deg.csv", muscles=("Rectus Femoris", "vas_lat_r", "Tib Ant"),
                           emg=known_emg(3))
    assert read(path).muscles == ("RF", "VL", "TA")


def test_leeds_csv_with_irregular_sampling_is_refused(tmp_path):
    times = np.arange(N_SAMPLES) / RATE_HZ
    times[500:] += 0.01  # a 20-sample gap
    path = write_leeds_csv(tmp_path / "p1_0deg.csv", times=times)
    with pytest.raises(InputError, match="not uniformly sampled"):
        read(path)


# --- C3D ---------------------------------------------------------------------------------------

def test_c3d_analog_channels_round_trip_in_volts_with_aux_and_events(c3d_file):
    recording = read(c3d_file)
    assert recording.format == "c3d"
    assert recording.muscles == ("RF", "VL")
    assert recording.rate_hz == RATE_HZ
    np.testing.assert_allclose(recording.emg, known_emg(2), rtol=1e-6, atol=1e-12)  # mV in the file
    np.testing.assert_allclose(recording.aux["knee_angle"].data, np.linspace(90.0, 10.0, N_SAMPLES), rtol=1e-6)
    np.testing.assert_allclose(recording.aux["torque"].data, np.linspace(0.0, 50.0, N_SAMPLES), rtol=1e-6)
    assert recording.aux["torque"].unit == "N·m" and recording.aux["knee_angle"].unit == "deg"
    assert [(e.name, round(e.time_s, 6)) for e in recording.events] == [("General Onset", 0.1), ("General Offset", 0.4)]


def test_c3d_microvolt_channels_and_an_internal_knee_angle_are_converted(tmp_path):
    emg_uv = known_emg(1) * 1e6
    internal = np.full(N_SAMPLES, 120.0)  # internal angle 120 deg = 60 deg of flexion
    path = write_c3d(tmp_path / "uv.c3d", labels=["BF", "knee angle"], units=["uV", "deg"],
                     data=np.vstack([emg_uv, internal]), rate_hz=RATE_HZ)
    recording = read(path, knee_angle_convention="internal")
    np.testing.assert_allclose(recording.emg, known_emg(1), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(recording.aux["knee_angle"].data, 60.0)


def test_c3d_channel_without_a_unit_needs_the_unit_option(tmp_path):
    path = write_c3d(tmp_path / "nounit.c3d", labels=["RF"], units=[""], data=known_emg(1), rate_hz=RATE_HZ)
    with pytest.raises(InputError, match="does not say its unit"):
        read(path)
    np.testing.assert_allclose(read(path, unit="V").emg, known_emg(1), rtol=1e-6, atol=1e-12)


# --- EDF / BDF ---------------------------------------------------------------------------------

def _edf_resolution(signal, bits=16):
    span = float(f"{float(np.max(np.abs(signal))) * 1.1:.3g}")
    return 2 * span / (2 ** bits - 1)


def test_edf_round_trips_microvolts_to_volts_with_a_slower_angle_and_annotations(edf_file):
    recording = read(edf_file)
    assert recording.format == "edf"
    assert recording.muscles == ("RF", "VM", "ST")
    assert recording.rate_hz == RATE_HZ and recording.n_samples == EDF_SAMPLES
    expected = known_emg(3, EDF_SAMPLES)
    for row, truth in zip(recording.emg, expected):
        # EDF stores 16-bit integers: exact to one digital step of the physical range
        np.testing.assert_allclose(row, truth, atol=_edf_resolution(truth * 1e6) * 1e-6)
    angle = recording.aux["knee_angle"]
    assert (angle.rate_hz, angle.unit, len(angle.data)) == (100.0, "deg", 100)
    np.testing.assert_allclose(angle.data, np.linspace(0, 90, 100), atol=_edf_resolution(np.linspace(0, 90, 100)))
    assert [(e.name, e.time_s) for e in recording.events] == [("trial 1", 0.25)]


def test_bdf_round_trips_with_24_bit_precision(bdf_file):
    recording = read(bdf_file)
    assert recording.muscles == ("TA", "MG") and recording.metadata["variant"] == "bdf"
    for row, truth in zip(recording.emg, known_emg(2, EDF_SAMPLES)):
        np.testing.assert_allclose(row, truth, atol=_edf_resolution(truth * 1e3, bits=24) * 1e-3)


def test_edf_mapping_names_channels_by_label(tmp_path):
    path = write_edf(tmp_path / "ch.edf", labels=["EMG1", "EMG2"], units=["mV", "mV"],
                     signals=list(known_emg(2, EDF_SAMPLES) * 1e3), rates=[RATE_HZ, RATE_HZ])
    recording = read(path, mapping={"EMG1": "vastus medialis", "EMG2": "-"})
    assert recording.muscles == ("VM",)


# --- generic CSV/TSV ---------------------------------------------------------------------------

def test_generic_tsv_with_a_time_column_in_ms_and_units_in_the_header(generic_tsv):
    recording = read(generic_tsv, mapping={"Ch1": "RF", "Ch2": "VL"})
    assert recording.format == "csv"
    assert recording.muscles == ("RF", "VL")
    assert recording.rate_hz == pytest.approx(RATE_HZ, rel=1e-6)
    np.testing.assert_allclose(recording.emg, known_emg(2), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(recording.aux["torque"].data, np.linspace(0, 20, N_SAMPLES), rtol=1e-6)


def test_generic_csv_without_time_column_needs_a_rate_and_a_unit(tmp_path):
    path = tmp_path / "plain.csv"
    np.savetxt(path, known_emg(2).T * 1e6, delimiter=",", header="A,B", comments="", fmt="%.6f")
    mapping = {0: "ST", "B": "BF"}  # by index and by name
    with pytest.raises(InputError, match="no time column"):
        read(path, mapping=mapping, unit="uV")
    with pytest.raises(InputError, match="unit of column 'A' is not stated"):
        read(path, mapping=mapping, rate_hz=RATE_HZ)
    recording = read(path, mapping=mapping, rate_hz=RATE_HZ, unit="uV")
    assert recording.muscles == ("ST", "BF") and recording.rate_hz == RATE_HZ
    np.testing.assert_allclose(recording.emg, known_emg(2), atol=1e-12)


def test_options_a_reader_does_not_take_are_refused(leeds_file):
    with pytest.raises(InputError, match="rate_hz"):
        read(leeds_file, rate_hz=2000)
    with pytest.raises(InputError, match="time_colum"):
        read(leeds_file, time_colum="t")
    with pytest.raises(InputError, match="allowed formats"):
        read(leeds_file, fmt="xls")
