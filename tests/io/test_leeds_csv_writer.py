"""The Leeds CSV writer round-trips with the reader: the same samples, names, rate and dynamometer columns."""

from __future__ import annotations

import numpy as np
import pytest

from synergysim.errors import InputError
from synergysim.io.leeds_csv import read_leeds_csv, write_leeds_csv
from synergysim.recording import AuxSignal, Recording


def _recording(rate_hz: float, n: int = 3001, *, aux: bool = True, muscles=("RF", "VL", "BF", "TA")) -> Recording:
    rng = np.random.default_rng(4)
    emg = np.round(rng.normal(0.0, 3e-4, (len(muscles), n)), 7) + 0.0  # at the layout's resolution, 0.1 uV
    signals = {}
    if aux:
        torque = np.round(80.0 + 20.0 * np.sin(np.arange(n) / 300.0), 2)
        angle = np.round(60.0 - 1.5 * np.sin(np.arange(n) / 300.0) ** 2, 2)
        signals = {"torque": AuxSignal("torque", torque, rate_hz, "N·m"),
                   "knee_angle": AuxSignal("knee_angle", angle, rate_hz, "deg")}
    return Recording(emg=emg, rate_hz=rate_hz, muscles=muscles, aux=signals)


@pytest.mark.parametrize("rate_hz", [1e6 / 519, 1500.0])  # a whole-microsecond period (6 decimals) and not (9)
def test_write_then_read_gives_the_same_recording(tmp_path, rate_hz):
    written = _recording(rate_hz)
    path = tmp_path / "Supine" / "60deg" / "p4" / "p4_60deg.csv"
    write_leeds_csv(path, written)
    assert path.read_text().splitlines()[0] == '"Times","RF","VL","BF","TA","Torque","Angle"'
    read = read_leeds_csv(path)
    assert read.muscles == written.muscles
    np.testing.assert_array_equal(read.emg, written.emg)  # 7 decimals of volts hold the samples exactly
    assert read.rate_hz == pytest.approx(written.rate_hz, rel=1e-9)
    assert read.n_samples == written.n_samples
    assert set(read.aux) == {"torque", "knee_angle"}
    for name in ("torque", "knee_angle"):
        assert read.aux[name].unit == written.aux[name].unit
        np.testing.assert_allclose(read.aux[name].data, written.aux[name].data, rtol=0, atol=1e-9)
    assert (read.subject, read.knee_angle_deg) == ("p4", 60.0)  # from the file name the layout gives it


def test_a_recording_without_a_dynamometer_has_no_torque_columns(tmp_path):
    path = tmp_path / "p1_0deg.csv"
    write_leeds_csv(path, _recording(2000.0, aux=False))
    assert path.read_text().splitlines()[0] == '"Times","RF","VL","BF","TA"'
    assert read_leeds_csv(path).aux == {}


def test_emg_finer_than_the_layout_is_rounded_to_its_resolution(tmp_path):
    recording = _recording(2000.0, aux=False)
    recording.emg = recording.emg + 3.3e-9  # below 0.1 uV
    write_leeds_csv(tmp_path / "a.csv", recording)
    read = read_leeds_csv(tmp_path / "a.csv")
    assert np.abs(read.emg - recording.emg).max() <= 0.5e-7 + 1e-15
    assert np.abs(read.emg - recording.emg).max() > 3e-9


def test_signals_the_layout_cannot_hold_are_refused_and_nothing_is_written(tmp_path):
    recording = _recording(2000.0)
    recording.aux["force"] = AuxSignal("force", np.zeros(recording.n_samples), 2000.0, "N")
    with pytest.raises(InputError, match="no column for the signal.*force"):
        write_leeds_csv(tmp_path / "a.csv", recording)
    recording = _recording(2000.0)
    recording.aux["torque"] = AuxSignal("torque", np.zeros(100), 100.0, "N·m")
    with pytest.raises(InputError, match="not sampled with the EMG"):
        write_leeds_csv(tmp_path / "a.csv", recording)
    recording = _recording(2000.0)
    recording.aux["torque"] = AuxSignal("torque", np.zeros(recording.n_samples), 2000.0, "N.mm")
    with pytest.raises(InputError, match="in N.mm"):
        write_leeds_csv(tmp_path / "a.csv", recording)
    assert list(tmp_path.iterdir()) == []


def test_a_synthetic_recording_reads_back_with_its_torque(tmp_path):
    pytest.importorskip("opensim")
    from synergysim.simulation import simulate_recording

    recording, truth = simulate_recording(subject="p1", knee_angle_deg=60, n_trials=1, seed=2, trial_s=1.0,
                                          rest_s=0.5, with_torque=True)
    write_leeds_csv(tmp_path / truth["file"], recording)
    read = read_leeds_csv(tmp_path / truth["file"])
    assert read.muscles == recording.muscles
    np.testing.assert_array_equal(read.emg, recording.emg)
    assert read.rate_hz == pytest.approx(recording.rate_hz, rel=1e-12)
    for name in ("torque", "knee_angle"):
        np.testing.assert_allclose(read.aux[name].data, recording.aux[name].data, rtol=0, atol=1e-9)


# --- the writer's bytes are those of Python's % formatting --------------------------------------------------------
# The writer prints its columns with numpy (synergysim.io.leeds_csv._fixed_decimals) and only the rows it cannot
# print with certainty with %. `_reference_csv` is the writer as it was before (one `row % tuple(values)` per
# sample): the reference every test below holds the bytes to.


def _reference_csv(recording) -> bytes:
    from synergysim.io.leeds_csv import (
        AUX_DECIMALS, EMG_DECIMALS, LAYOUT_COLUMNS, TIME_DECIMALS, TIME_DECIMALS_INEXACT,
    )

    period_us = 1e6 / recording.rate_hz
    exact = abs(period_us - round(period_us)) < 1e-9
    times = np.arange(recording.n_samples) * (round(period_us) * 1e-6) if exact else recording.times()
    extra = [(label, recording.aux[name].data) for label, name in LAYOUT_COLUMNS if name in recording.aux]
    header = ",".join(f'"{name}"' for name in ("Times", *recording.muscles, *(e[0] for e in extra))) + "\n"
    row = (f"%.{TIME_DECIMALS}f" if exact else f"%.{TIME_DECIMALS_INEXACT}f") \
        + f",%.{EMG_DECIMALS}f" * recording.emg.shape[0] + f",%.{AUX_DECIMALS}f" * len(extra)
    table = np.column_stack([times, recording.emg.T, *(e[1] for e in extra)]).tolist()
    return (header + "".join(row % tuple(values) + "\n" for values in table)).encode("utf-8")


def _written(tmp_path, recording) -> bytes:
    import io

    from synergysim.io.leeds_csv import format_leeds_csv

    path = tmp_path / "p1_0deg.csv"
    write_leeds_csv(path, recording)
    stream = io.StringIO()
    format_leeds_csv(stream, recording)
    assert stream.getvalue().encode("utf-8") == path.read_bytes()  # the text stream gets the same text
    return path.read_bytes()


def _near_ties(rng, decimals: int, n: int) -> np.ndarray:
    """Values at and beside the rounding ties of ``decimals`` decimals, of both signs.

    Exact ties: m * 2**-(decimals + 1) for an odd m is m * 5**decimals / 2 units of 10**-decimals,
    an odd number of half units. Then the nearest doubles to the decimal ``k.5`` units, which lie
    just above or below the tie while their product by 10**decimals often rounds onto it in
    float64; and the doubles next to each.
    """
    odd = 2 * rng.integers(0, 2 ** 20, n) + 1
    exact = np.array([m * 2.0 ** -(decimals + 1) for m in odd.tolist()])
    k = rng.integers(0, 10 ** 6, n)
    decimal = np.array([float(f"{q}.5e-{decimals}") for q in k.tolist()])
    values = np.concatenate([exact, decimal])
    values = np.concatenate([values, np.nextafter(values, np.inf), np.nextafter(values, -np.inf)])
    return values * rng.choice([-1.0, 1.0], len(values))


def _odd_values(rng, decimals: int) -> np.ndarray:
    """Zeros, negatives that round to zero, subnormals, large and non-finite values."""
    unit = 10.0 ** -decimals
    return np.array([
        0.0, -0.0, unit * 0.49, -unit * 0.49, -unit * 0.5, -unit * 0.51, -1e-300, 5e-324, -5e-324, unit, -unit,
        1.0, -1.0, 9.9999999999, -9.99999999, 123.456789012, 1e6 + 0.5 * unit, 2.0 ** 40, -(2.0 ** 45) / 3,
        1e15, 2.0 ** 52, 1e16, -1e20, 1e300, -1.7e308, np.nan, -np.nan, np.inf, -np.inf,
        *rng.uniform(-1, 1, 10) * 10.0 ** rng.integers(-12, 14, 10),
    ])


def _table_recording(rate_hz: float, emg: np.ndarray, aux: dict | None = None) -> Recording:
    """A recording holding ``emg`` (channels x samples) as given, checks or not (the writer writes what it holds)."""
    recording = Recording(emg=np.zeros_like(emg), rate_hz=rate_hz, muscles=tuple(f"EMG{i}" for i in range(len(emg))))
    recording.emg = emg
    recording.aux = {name: AuxSignal(name, data, rate_hz, unit) for name, (data, unit) in (aux or {}).items()}
    return recording


def test_the_naive_rounding_of_the_near_ties_differs_from_percent_formatting():
    # the adversarial values of the tests below are adversarial: rounding the float64 product by 10**7 (what a
    # fast writer without the tie check would print) gives another last digit than "%.7f" for some of them
    values = _near_ties(np.random.default_rng(1), 7, 500)
    naive = [f"{'-' if np.signbit(v) else ''}{int(r) // 10 ** 7}.{int(r) % 10 ** 7:07d}"
             for v, r in zip(values, np.rint(np.abs(values) * 1e7))]
    wrong = sum(a != "%.7f" % v for a, v in zip(naive, values.tolist()))
    assert wrong > 50


@pytest.mark.parametrize("rate_hz", [1e6 / 526, 1500.0])  # Times with 6 decimals, and with 9
def test_the_bytes_are_those_of_percent_formatting_for_random_and_adversarial_values(tmp_path, rate_hz):
    rng = np.random.default_rng(2026)
    n = 6000
    emg = np.vstack([
        np.round(rng.normal(0.0, 3e-4, n), 7) + 0.0,  # the synthetic study's samples: 0.1 uV steps
        rng.normal(0.0, 3e-4, n),  # finer than the layout
        rng.uniform(-0.01, 0.01, n),  # the whole EMG range
        np.resize(_near_ties(rng, 7, 500), n),
        np.resize(_odd_values(rng, 7), n),
        rng.choice([-1.0, 1.0], n) * rng.integers(0, 3, n) * 1e-7,  # -0.0000001, 0, 0.0000002 ...
    ])
    torque = np.concatenate([np.round(rng.uniform(-150, 300, n - 1500), 2), _near_ties(rng, 2, 250)])
    angle = np.concatenate([rng.uniform(-5, 120, n - len(_odd_values(rng, 2))), _odd_values(rng, 2)])
    recording = _table_recording(rate_hz, emg, {"torque": (torque, "N·m"), "knee_angle": (angle, "deg")})
    assert _written(tmp_path, recording) == _reference_csv(recording)


def test_the_inexact_times_near_their_ties_are_those_of_percent_formatting(tmp_path):
    # Times with 9 decimals (a period of 976.5625 us): every odd sample's time, i / 2**10 s, is a tie of the ninth
    recording = _table_recording(1024.0, np.zeros((1, 20000)))
    assert ("%.9f" % recording.times()[1], "%.9f" % recording.times()[3]) == ("0.000976562", "0.002929688")
    assert _written(tmp_path, recording) == _reference_csv(recording)


def test_rows_printed_by_percent_at_the_edges_of_the_writers_blocks(tmp_path, monkeypatch):
    # the rows printed by % (a tie, NaN, -0.0) first, last and next to each other in a block, and blocks of one row
    from synergysim.io import leeds_csv

    for rows_per_chunk in (1, 7, 64):
        monkeypatch.setattr(leeds_csv, "ROWS_PER_CHUNK", rows_per_chunk)
        emg = np.round(np.random.default_rng(rows_per_chunk).normal(0.0, 3e-4, (2, 150)), 7) + 0.0
        for i in (0, 6, 7, 8, 13, 14, 63, 64, 65, 100, 101, 149):
            emg[i % 2, i] = (np.nan, -0.0, 1 / 256, -3 / 256)[i % 4]
        recording = _table_recording(2000.0, emg)
        assert _written(tmp_path, recording) == _reference_csv(recording)


def test_a_synthetic_study_recording_is_written_as_before(tmp_path):
    from synergysim.simulation import simulate_recording

    recording, _ = simulate_recording(subject="p2", knee_angle_deg=20, n_trials=2, seed=4, trial_s=1.0, rest_s=0.5)
    assert _written(tmp_path, recording) == _reference_csv(recording)
