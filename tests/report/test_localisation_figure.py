"""The trial-localisation figure (the paper's Fig. 5 per recording, ``report.figures``) and the
compact data a run stores for it (``report.figure_data``): its three panels hold the
localisation's data, the EMG envelope keeps every peak, the data survive the ``.npz`` file and the
page's packing, a reused Figure draws the same picture as a new one, and ``figure_png`` writes a
PNG of the expected size."""

from __future__ import annotations

import io

import numpy as np
import pytest

from synergysim.emg.trials import locate_recording_activity
from synergysim.report.figure_data import envelope as _envelope
from synergysim.report.figure_data import _ENCODED, localisation_data, figure_data_npz, read_npz
from synergysim.report.figures import figure_png, trial_localisation_figure


@pytest.fixture(scope="module")
def localised():
    from synergysim.simulation import simulate_recording

    found = []
    for angle, trials in ((60, 3), (0, 4)):
        recording, _ = simulate_recording(subject="p1", knee_angle_deg=angle, n_trials=trials, seed=4, trial_s=2.0,
                                          rest_s=2.0, artefact_probability=0.0)
        localisation = locate_recording_activity(recording, n_trials=trials)
        assert len(localisation.trials) == trials
        found.append((recording, localisation))
    return found


def _figure(recording, localisation, **kwargs):
    return trial_localisation_figure(localisation_data(recording, localisation), **kwargs)


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(png)) as image:
        return np.asarray(image.convert("RGBA"))


def test_the_three_panels_hold_the_localisation(localised):
    recording, localisation = localised[0]
    figure = _figure(recording, localisation)
    spectrogram, curve, emg = figure.axes
    assert len(figure.axes) == 3
    # panel 1: the summed spectrogram in dB over the localisation's times and frequencies
    (image,) = spectrogram.images
    power = np.asarray(localisation.spectrogram)
    decibels = 10 * np.log10(power + np.finfo(float).tiny)
    half_level = (decibels.max() - decibels.min()) / 510  # 256 levels, the colour map's
    assert np.abs(image.get_array() - decibels).max() <= half_level * 1.0001
    times, freqs = localisation.times_s, localisation.frequencies_hz
    assert image.get_extent() == [times[0], times[-1], freqs[0], freqs[-1]]
    assert spectrogram.get_ylim() == (0, min(freqs.max(), 500))
    # panel 2: the activity curve and the threshold, each trial's span shaded
    activity, threshold = curve.lines
    np.testing.assert_array_equal(activity.get_xdata(), times)
    np.testing.assert_array_equal(activity.get_ydata(), localisation.curve)
    assert list(threshold.get_ydata()) == [localisation.threshold] * 2
    spans = [(t.start_s, t.end_s) for t in localisation.trials]
    for axis in (curve, emg):
        drawn = sorted((p.get_x(), p.get_x() + p.get_width()) for p in axis.patches)
        np.testing.assert_allclose(drawn, spans, rtol=1e-12)
    # panel 3: one line per muscle (mV) in the legend, the centres as crosses at 0
    assert [line.get_label() for line in emg.lines[:-1]] == list(recording.muscles)
    assert [text.get_text() for text in emg.get_legend().get_texts()] == list(recording.muscles)
    centres = emg.lines[-1]
    assert centres.get_marker() == "x" and list(centres.get_ydata()) == [0.0] * len(localisation.trials)
    assert list(centres.get_xdata()) == [t.centre_s for t in localisation.trials]
    assert f"{len(localisation.trials)} trials found" in emg.get_title()
    assert f"SNR {localisation.snr_db:.0f} dB" in curve.get_title()


def test_the_emg_is_drawn_as_its_envelope_with_every_peak(localised):
    recording, localisation = localised[0]
    figure = trial_localisation_figure(localisation_data(recording, localisation, runs=500))
    for row, line in enumerate(figure.axes[2].lines[: len(recording.muscles)]):
        drawn = np.asarray(line.get_ydata())
        assert len(drawn) == 1000 < recording.n_samples
        # the highest and lowest samples are drawn (a stride through the samples misses them)
        assert drawn.max() == np.float32(recording.emg[row].max() * 1e3)
        assert drawn.min() == np.float32(recording.emg[row].min() * 1e3)
        x = np.asarray(line.get_xdata())
        assert x[0] == 0.0 and x[-1] == recording.times()[-1] and np.all(np.diff(x) >= 0)


def test_envelope_keeps_each_runs_extremes_and_short_data():
    t = np.arange(10.0)
    data = np.array([[0, 5, 1, 2, -3, 4, 9, 0, 1, 2.0]])
    x, y = _envelope(t, data, runs=2)  # runs: samples 0-4 and 5-9
    np.testing.assert_array_equal(x, [0, 4, 5, 9])
    np.testing.assert_array_equal(y, [[-3, 5, 0, 9]])
    same_x, same_y = _envelope(t, data, runs=5)
    assert same_x is t and same_y is data


def test_a_reused_figure_draws_the_same_picture_as_a_new_one(localised):
    (first, first_found), (second, second_found) = localised
    reused = _figure(first, first_found)
    figure_png(reused, dpi=40)
    assert _figure(second, second_found, figure=reused) is reused
    new = _figure(second, second_found)
    assert [(a.get_xlim(), a.get_ylim()) for a in reused.axes] == [(a.get_xlim(), a.get_ylim()) for a in new.axes]
    assert [len(a.lines) for a in reused.axes] == [len(a.lines) for a in new.axes]
    np.testing.assert_array_equal(_pixels(figure_png(reused, dpi=40)), _pixels(figure_png(new, dpi=40)))


def test_only_a_localisation_figure_can_be_reused(localised):
    from matplotlib.figure import Figure

    recording, localisation = localised[0]
    with pytest.raises(ValueError, match="trial_localisation_figure"):
        _figure(recording, localisation, figure=Figure())


def test_figure_png_writes_the_figure_at_its_dpi(localised):
    recording, localisation = localised[0]
    figure = _figure(recording, localisation)
    png = figure_png(figure, dpi=80)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert _pixels(png).shape == (432, 640, 4)  # 8 x 5.4 inches at 80 dpi
    tighter = figure_png(figure, dpi=80, compress_level=9)
    np.testing.assert_array_equal(_pixels(tighter), _pixels(png))  # the level changes the bytes, not the picture
    assert _pixels(figure_png(figure, dpi=40)).shape == (216, 320, 4)


def test_the_stored_data_read_back_equal_and_small(localised, tmp_path):
    """The ``.npz`` a run writes reads back (without pickle) to the same arrays, a small share of
    the recording's samples; the page's packing keeps the EMG within 1/32767 of each muscle's
    largest value and the trials exactly."""
    import base64

    from synergysim.report.charts import localisation_chart

    recording, localisation = localised[1]
    data = localisation_data(recording, localisation)
    path = tmp_path / "r.npz"
    path.write_bytes(figure_data_npz(data))
    _ENCODED.clear()  # parsed (not the arrays this process encoded)
    back = read_npz(path)
    assert sorted(back) == sorted(data)
    for key, value in data.items():
        np.testing.assert_array_equal(back[key], value)
    assert back["method"] == "emg" and list(back["muscles"]) == list(recording.muscles)
    assert path.stat().st_size < recording.emg.nbytes / 10
    packed = localisation_chart(back)
    emg = np.frombuffer(base64.b64decode(packed["emg"]), "<i2").reshape(len(recording.muscles), -1) * np.array(packed["scale"])[:, None]
    top = np.abs(data["emg_mv"]).max(axis=1, keepdims=True)
    assert np.all(np.abs(emg - data["emg_mv"]) <= top / 32767 * 0.5 + 1e-9)
    assert packed["trials"]["start_s"] == [t.start_s for t in localisation.trials]
    assert packed["trials"]["centre_s"] == [t.centre_s for t in localisation.trials]


def test_a_damaged_data_file_is_an_input_error_naming_it(tmp_path):
    from synergysim.errors import InputError

    path = tmp_path / "r.npz"
    path.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match="damaged") as caught:
        read_npz(path)
    assert caught.value.source == str(path)


def test_a_file_this_process_just_wrote_is_read_unparsed_and_the_same(localised, tmp_path, monkeypatch):
    """The run's report reads the figure data the run just wrote from memory, while the file holds
    the very bytes encoded: the same keys, values, dtypes and Python scalars as parsing gives; a
    file with other bytes is parsed."""
    recording, localisation = localised[1]
    data = localisation_data(recording, localisation)
    path = tmp_path / "r.npz"
    path.write_bytes(figure_data_npz(data))
    _ENCODED.clear()
    parsed = read_npz(path)
    path.write_bytes(figure_data_npz(data))
    calls = []
    real = np.load
    monkeypatch.setattr(np, "load", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    kept = read_npz(path)
    assert calls == [] and sorted(kept) == sorted(parsed)
    for key, value in parsed.items():
        assert type(kept[key]) is type(value), key
        if isinstance(value, np.ndarray):
            assert kept[key].dtype == value.dtype and np.array_equal(kept[key], value), key
        else:
            assert kept[key] == value, key
    kept["curve"][:] = 0  # a copy: the next read is not changed
    assert np.array_equal(read_npz(path)["curve"], parsed["curve"]) and calls == []
    other = dict(data, threshold=np.float64(data["threshold"] + 1))
    _ENCODED.clear()
    path.write_bytes(figure_data_npz(other))
    _ENCODED.clear()
    assert read_npz(path)["threshold"] == data["threshold"] + 1 and calls == [1]
