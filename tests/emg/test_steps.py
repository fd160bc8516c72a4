"""Known-answer tests of the single steps: spectrum, cut-off, feature, filters, quality, normalisation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.signal import welch

from synergysim.emg.features import frequency_weighted_amplitude, moving_rms, window_rms
from synergysim.emg.filters import band_edges, bandpass, envelope_recording, linear_envelope, lowpass, remove_dc
from synergysim.emg.normalise import normalise_features, normalise_table
from synergysim.emg.quality import channel_quality
from synergysim.emg.spectrum import amplitude_spectrum, average_spectrum, cutoff_frequency
from synergysim.errors import InputError

RATE = 2000.0


def test_amplitude_spectrum_of_white_noise_matches_welch():
    rng = np.random.default_rng(0)
    x = 3e-5 * rng.standard_normal(20000)
    freqs, amplitude = amplitude_spectrum(x, RATE)
    # one-sided PSD = 2 |V|^2; compare its mean level with scipy's Welch estimate
    _, psd = welch(x, fs=RATE, nperseg=1024)
    assert np.mean(2 * amplitude[1:-1] ** 2) == pytest.approx(np.mean(psd[1:-1]), rel=0.05)
    assert np.mean(psd[1:-1]) == pytest.approx(2 * (3e-5) ** 2 / RATE, rel=0.05)


def test_average_spectrum_puts_segments_of_any_length_on_one_grid():
    rng = np.random.default_rng(1)
    short, long = rng.standard_normal(4000), rng.standard_normal(9000)
    freqs, amplitude = average_spectrum([short, long], [RATE, 1900.0])
    assert freqs[-1] == pytest.approx(950.0) and np.diff(freqs).max() == pytest.approx(1.0)
    # unit-variance white noise: mean amplitude^2 = 1 / rate (one value for each segment's rate)
    assert np.mean(amplitude[5:-5] ** 2) == pytest.approx(np.mean([1 / RATE, 1 / 1900.0]) * np.pi / 4, rel=0.1)
    with pytest.raises(InputError):
        average_spectrum([], RATE)


def test_cutoff_is_the_top_of_a_planted_high_amplitude_band():
    # a few high-amplitude low frequencies (20-120 Hz) above a long low tail (the paper's Fig. 6 shape)
    rng = np.random.default_rng(2)
    freqs = np.arange(0.0, 1001.0)
    amplitude = 1e-6 * (0.1 + 0.02 * rng.random(len(freqs)))
    band = (freqs >= 20) & (freqs <= 120)
    amplitude[band] = 1e-6 * rng.uniform(0.8, 1.0, band.sum())
    result = cutoff_frequency(freqs, amplitude)
    assert result.cutoff_hz == pytest.approx(120.0, abs=2.0)
    assert amplitude[band].min() >= result.threshold * 0.5
    assert result.counts.sum() == np.sum(freqs >= 20)
    assert result.envelope.sum() == pytest.approx(result.counts.sum(), rel=1e-6)  # a binomial pmf scaled


def test_frequency_weighted_amplitude_known_answers():
    t = np.arange(int(4 * RATE)) / RATE
    sine = 2e-4 * np.sin(2 * np.pi * 80 * t)
    # one bin-exact sinusoid: F = f0 * A / (2 * sqrt(T))
    assert frequency_weighted_amplitude(sine, RATE, cutoff_hz=200) == pytest.approx(80 * 2e-4 / (2 * 2.0), rel=1e-6)
    # above the cut-off it does not count
    assert frequency_weighted_amplitude(sine, RATE, cutoff_hz=60) == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(3)
    noise = rng.standard_normal(int(8 * RATE))
    f_full = frequency_weighted_amplitude(noise, RATE, cutoff_hz=300)
    assert frequency_weighted_amplitude(2 * noise, RATE, cutoff_hz=300) == pytest.approx(2 * f_full)
    # independent of the trial length for a stationary signal
    assert frequency_weighted_amplitude(noise[: int(3 * RATE)], RATE, cutoff_hz=300) == pytest.approx(f_full, rel=0.05)
    with pytest.raises(InputError, match="cutoff_hz"):
        frequency_weighted_amplitude(noise, RATE, cutoff_hz=10)


def test_bandpass_passes_the_band_without_lag_and_stops_outside():
    t = np.arange(int(2 * RATE)) / RATE
    def gain(f):
        x = np.sin(2 * np.pi * f * t)
        y = bandpass(x, RATE)
        core = slice(int(0.5 * RATE), int(1.5 * RATE))
        return np.std(y[core]) / np.std(x[core]), y, x
    g100, y, x = gain(100.0)
    assert g100 == pytest.approx(1.0, abs=0.01)
    lags = np.arange(-20, 21)
    core = slice(1000, 3000)
    xc = [np.dot(x[core], np.roll(y, lag)[core]) for lag in lags]
    assert lags[int(np.argmax(xc))] == 0  # zero phase lag
    assert gain(5.0)[0] < 0.01 and gain(700.0)[0] < 0.01


def test_upper_band_edge_is_clipped_below_nyquist_with_a_note():
    low, high, note = band_edges(900.0, 20.0, 450.0)
    assert high == pytest.approx(0.95 * 450.0) and "clipped" in note
    assert band_edges(2000.0, 20.0, 450.0) == (20.0, 450.0, "")
    y = bandpass(np.random.default_rng(0).standard_normal(9000), 900.0)  # must not fail at Nyquist
    assert np.all(np.isfinite(y))
    with pytest.raises(InputError, match="envelope_hz"):
        lowpass(np.zeros(100), RATE, cutoff_hz=1500.0)


def test_linear_envelope_of_constant_noise_is_its_mean_rectified_value(make_emg):
    rng = np.random.default_rng(4)
    x = 1e-4 * rng.standard_normal(int(6 * RATE)) + 5e-3  # with a DC offset
    env = linear_envelope(x, RATE)
    core = env[int(RATE):int(5 * RATE)]
    # band-limited Gaussian with std s (the 20-450 Hz part of white noise): mean |x| = s * sqrt(2/pi)
    s = 1e-4 * np.sqrt((450 - 20) / (RATE / 2))
    assert np.mean(core) == pytest.approx(s * np.sqrt(2 / np.pi), rel=0.05)
    assert remove_dc(np.array([[1.0, 3.0]])).tolist() == [[-1.0, 1.0]]
    recording, _ = make_emg(n_trials=1, seed=0)
    enveloped = envelope_recording(recording)
    assert enveloped.emg.shape == recording.emg.shape and np.all(enveloped.emg >= 0)
    assert "band-pass 20-450 Hz" in enveloped.history[-1] and "6 Hz" in enveloped.history[-1]


def test_window_rms_and_moving_rms():
    x = np.concatenate([np.zeros(2000), 3.0 * np.ones(4000), np.zeros(2000)])
    assert window_rms(x, RATE, start_s=1.0, end_s=3.0, window_s=1.0) == pytest.approx(3.0)
    assert window_rms(x, RATE, start_s=0.0, end_s=4.0, window_s=None) == pytest.approx(3.0 * np.sqrt(0.5))
    assert moving_rms(x, RATE, window_s=0.5).max() == pytest.approx(3.0)
    with pytest.raises(InputError):
        window_rms(x, RATE, start_s=10.0, end_s=11.0)


def test_channel_quality_flags_flat_and_clipped_channels():
    rng = np.random.default_rng(5)
    good = 1e-4 * rng.standard_normal(20000)
    clipped = np.clip(1e-4 * rng.standard_normal(20000), -1e-4, 1e-4)  # 32 % of samples at the rails
    flat = np.full(20000, 2e-5)
    tiny = 1e-9 * rng.standard_normal(20000)
    flags = channel_quality(np.vstack([good, clipped, flat, tiny]), ["RF", "VL", "VM", "ST"])
    assert flags["flag"].tolist() == ["ok", "clipped", "flat", "flat"]
    assert flags.loc[1, "clipped_fraction"] == pytest.approx(0.317, abs=0.02)


def test_normalisation_one_reference_per_subject():
    table = pd.DataFrame({
        "recording": ["a", "a", "a", "a", "b", "b"], "subject": ["s"] * 6, "trial": [1, 1, 2, 2, 1, 1],
        "muscle": ["RF", "ST", "RF", "ST", "RF", "ST"], "feature": [4.0, 1.0, 2.0, 0.5, 8.0, 10.0],
    })
    paper = normalise_table(table)  # relative to the subject's strongest RF (8), clipped
    assert paper["activation"].tolist() == [0.5, 0.125, 0.25, 0.0625, 1.0, 1.0]
    per_muscle = normalise_table(table, reference_muscle=None)
    assert per_muscle["activation"].tolist() == [0.5, 0.1, 0.25, 0.05, 1.0, 1.0]
    per_trial = normalise_table(table, scope="trial")
    assert per_trial["activation"].tolist() == [1.0, 0.25, 1.0, 0.25, 0.8, 1.0]
    given = normalise_table(table, reference_muscle=None, mvc={"s": {"RF": 16.0, "ST": 20.0}})
    assert given["activation"].tolist() == [0.25, 0.05, 0.125, 0.025, 0.5, 0.5]
    with pytest.raises(InputError, match="reference_muscle"):
        normalise_table(table, reference_muscle="VL")
    with pytest.raises(InputError, match="scope"):
        normalise_table(table, scope="world")
    assert np.isnan(normalise_features(np.array([1.0]), np.array([0.0]))[0])
