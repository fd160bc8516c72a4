"""Trial localisation against ground truth (the synthetic study) and its edge cases."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from synergysim.emg.trials import (
    Trial, activity_spectrogram, localise_trials, locate_activity, locate_recording_activity, segment_lengths,
    trials_from_events, trials_from_table,
)
from synergysim.errors import InputError
from synergysim.recording import Event, Recording
from synergysim.simulation import simulate_recording


def overlap_fraction(found: Trial, true: dict) -> float:
    """Intersection over union of a found and a true trial span."""
    inter = max(0.0, min(found.end_s, true["end_s"]) - max(found.start_s, true["start_s"]))
    union = max(found.end_s, true["end_s"]) - min(found.start_s, true["start_s"])
    return inter / union


def assert_matches_truth(trials, truth_trials, *, centre_tol_s=0.25, min_overlap=0.8):
    assert len(trials) == len(truth_trials)
    for found, true in zip(trials, truth_trials):
        assert abs(found.centre_s - true["centre_s"]) <= centre_tol_s
        assert overlap_fraction(found, true) >= min_overlap


@pytest.mark.parametrize("subject, angle", [("p1", 0), ("p2", 60), ("p3", 90)])
def test_synthetic_trials_found_with_line_noise_and_artefact(subject, angle):
    recording, truth = simulate_recording(subject=subject, knee_angle_deg=angle, seed=3, artefact_probability=1.0)
    assert truth["artefacts"] and all(c["line_amplitude_v"] > 0 for c in truth["channels"].values())
    trials = localise_trials(recording)
    assert_matches_truth(trials, truth["trials"])
    assert [t.index for t in trials] == list(range(1, 7))


def test_strong_line_noise_and_broadband_spike_are_not_trials(make_emg):
    # 20 uV mains (larger than the synthetic study's) and a 3 mV spike in a rest
    recording, truth = make_emg(artefact_s=10.5, line_uv=20.0, seed=2, efforts=[1, 1, 0.5, 1, 1, 1])
    found = locate_recording_activity(recording)
    assert_matches_truth(found.trials, truth["trials"])
    assert any("10.5" in note for note in found.notes)  # the spike was seen and dropped


def test_auto_chooses_the_number_of_contractions():
    recording, truth = simulate_recording(subject="p1", knee_angle_deg=20, n_trials=4, seed=5)
    assert_matches_truth(localise_trials(recording, n_trials="auto"), truth["trials"])


def test_fewer_contractions_than_k_are_not_split():
    recording, truth = simulate_recording(subject="p2", knee_angle_deg=20, n_trials=3, seed=7)
    found = locate_recording_activity(recording, n_trials=6)
    assert_matches_truth(found.trials, truth["trials"])
    assert any("fewer than the 6" in note for note in found.notes)


def test_a_single_contraction():
    recording, truth = simulate_recording(subject="p1", knee_angle_deg=60, n_trials=1, seed=1)
    assert_matches_truth(localise_trials(recording, n_trials=6), truth["trials"])


@pytest.mark.parametrize("with_artefact", [False, True])
def test_no_contraction_gives_zero_trials(with_artefact, make_emg):
    recording, _ = make_emg(n_trials=0, lead_s=10.0, artefact_s=6.0 if with_artefact else None, seed=4)
    found = locate_recording_activity(recording, n_trials=6)
    assert found.trials == []
    assert found.notes


def test_threshold_sits_between_noise_and_activity_in_db(make_emg):
    recording, _ = make_emg(seed=3)
    found = locate_recording_activity(recording, threshold_fraction=0.25)
    expected = found.noise * (found.activity / found.noise) ** 0.25
    assert found.threshold == pytest.approx(expected, rel=1e-9)
    assert found.noise < found.threshold < found.activity
    assert found.snr_db == pytest.approx(10 * np.log10(found.activity / found.noise))


def test_array_function_needs_a_rate_and_checks_options(make_emg):
    recording, _ = make_emg(n_trials=2, seed=0)
    with pytest.raises(TypeError):
        locate_activity(recording.emg)  # no default rate
    with pytest.raises(InputError, match="n_trials"):
        locate_activity(recording.emg, recording.rate_hz, n_trials=0)
    with pytest.raises(InputError, match="threshold_fraction"):
        locate_activity(recording.emg, recording.rate_hz, threshold_fraction=1.5)


def test_trials_from_events_and_table(tmp_path):
    events = [Event("start", 2.0), Event("stop", 7.0), Event("start", 12.0), Event("stop", 16.5), Event("mark", 9.0)]
    trials = trials_from_events(events, name="start", end_name="stop")
    assert [(t.start_s, t.end_s, t.centre_s) for t in trials] == [(2.0, 7.0, 4.5), (12.0, 16.5, 14.25)]
    fixed = trials_from_events(events, name="start", duration_s=5.0)
    assert [t.end_s for t in fixed] == [7.0, 17.0]
    with pytest.raises(InputError, match="duration_s"):
        trials_from_events(events, name="start")
    path = tmp_path / "times.csv"
    pd.DataFrame({"start_s": [12.0, 2.0], "end_s": [16.0, 7.0]}).to_csv(path, index=False)
    table_trials = trials_from_table(path)
    assert [(t.index, t.start_s, t.end_s) for t in table_trials] == [(1, 2.0, 7.0), (2, 12.0, 16.0)]
    assert trials_from_table([(1.0, 3.0)])[0].centre_s == 2.0
    with pytest.raises(InputError, match="ends"):
        trials_from_table([(3.0, 1.0)])
    bad = tmp_path / "bad.csv"
    bad.write_text("begin,finish\n1,2\n")
    with pytest.raises(InputError, match="start_s") as error:
        trials_from_table(bad)
    assert error.value.source == str(bad)
    broken = tmp_path / "broken.csv"
    broken.write_text("start_s,end_s,centre_s\n1,2,\nabc,5,4\n")
    with pytest.raises(InputError, match="start_s .*'abc' \\(row 2\\)") as error:
        trials_from_table(broken)
    assert error.value.source == str(broken)
    broken.write_text("start_s,end_s\n1,\n")
    with pytest.raises(InputError, match="end_s"):
        trials_from_table(broken)
    broken.write_text("start_s,end_s,centre_s\n1,3,\n")  # an empty centre is the middle
    assert trials_from_table(broken)[0].centre_s == 2.0


def test_recording_with_a_subset_of_muscles(make_emg):
    recording, truth = make_emg(seed=6)
    trials = localise_trials(recording, muscles=["RF", "VL"])
    assert_matches_truth(trials, truth["trials"])
    with pytest.raises(InputError, match="XX"):
        localise_trials(recording, muscles=["XX"])


def test_window_longer_than_recording_names_the_file():
    recording = Recording(emg=np.random.default_rng(0).standard_normal((2, 1000)) * 1e-5, rate_hz=2000.0,
                          muscles=("RF", "VL"), source="short.csv")
    with pytest.raises(InputError) as error:
        localise_trials(recording, window_s=1.0)
    assert error.value.source == "short.csv"


def test_a_stray_burst_in_a_rest_does_not_stretch_a_trial(make_emg):
    recording, truth = make_emg(n_trials=3, rest_s=20.0, seed=8)
    # a 1.5 s burst of RF activity in the middle of the second rest
    emg = recording.emg.copy()
    first = int((truth["trials"][1]["end_s"] + 9.0) * recording.rate_hz)
    emg[0, first:first + int(1.5 * recording.rate_hz)] += 1e-3 * np.random.default_rng(0).standard_normal(
        int(1.5 * recording.rate_hz))
    noisy = Recording(emg=emg, rate_hz=recording.rate_hz, muscles=recording.muscles)
    found = locate_recording_activity(noisy, n_trials=3)
    assert_matches_truth(found.trials, truth["trials"])
    assert any("longest are kept" in note for note in found.notes)


# ------------------------------------------------------------------ the activity spectrogram is scipy's


def _scipy_activity_spectrogram(emg, rate_hz, *, window_s=0.25, overlap=0.5, band_hz=(20.0, 450.0), nfft="fast"):
    """scipy.signal.spectrogram of every channel summed over channels, then the band: the
    localisation's spectrogram as it was computed before issue 22 (the reference), with scipy's
    own zero padding to ``nfft`` (``"fast"``: scipy.fft.next_fast_len; ``"nperseg"``: none)."""
    from scipy.fft import next_fast_len
    from scipy.signal import spectrogram

    emg = np.atleast_2d(np.asarray(emg, dtype=float))
    nperseg = max(8, int(round(window_s * rate_hz)))
    noverlap = min(nperseg - 1, int(round(overlap * nperseg)))
    nfft = {"fast": next_fast_len(nperseg, real=True), "nperseg": None}.get(nfft, nfft)
    freqs, times, power = spectrogram(emg, fs=rate_hz, window="hann", nperseg=nperseg, noverlap=noverlap,
                                      nfft=nfft, detrend="constant", axis=-1)
    power = power.sum(axis=0)
    if band_hz is not None:
        keep = (freqs >= band_hz[0]) & (freqs <= min(band_hz[1], rate_hz / 2))
        freqs, power = freqs[keep], power[keep]
    return freqs, times, power


@pytest.mark.parametrize("shape, rate_hz, options", [
    ((7, 20000), 1976.284584980237, {}),  # the paper's rate: 494-sample segments (even), FFT of 500
    ((7, 20000), 1976.284584980237, {"nfft": "nperseg"}),  # unpadded, as before issue 22
    ((7, 20000), 1923.0769230769231, {}),  # 481 = 13 x 37 samples, padded to 486
    ((3, 8000), 1901.1406844106464, {"nfft": 481}),  # 475 samples padded to an odd length
    ((3, 6001), 1000.0, {"window_s": 0.201}),  # odd segments (201): only bin 0 counted once
    ((1, 3001), 997.0, {}),  # one channel
    ((2, 4000), 2000.0, {"band_hz": None}),  # every bin, with 0 and Nyquist counted once
    ((4, 4000), 800.0, {"band_hz": (0.0, 1000.0)}),  # a band past Nyquist: clipped there
    ((2, 4000), 1001.0, {"window_s": 0.011, "overlap": 0.0, "band_hz": None}),  # short odd segments, no overlap
])
def test_activity_spectrogram_is_scipys_bit_for_bit(shape, rate_hz, options):
    rng = np.random.default_rng(sum(shape))
    # an offset, a drift and noise per channel: the mean removed per segment matters below 2 bins
    emg = rng.normal(0.0, 1e-5, shape) + rng.normal(0.0, 1e-3, (shape[0], 1)) + np.linspace(0, 1e-4, shape[1])
    got = activity_spectrogram(emg, rate_hz, **options)
    want = _scipy_activity_spectrogram(emg, rate_hz, **options)
    for a, b in zip(got, want):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    # laid out as before: the activity curve (the sum over frequencies) is the same to the last bit
    np.testing.assert_array_equal(got[2].sum(axis=0), want[2].sum(axis=0))


def test_localisation_is_unchanged_by_the_spectrogram_path(make_emg, monkeypatch):
    # the whole localisation (curve, threshold, trials, notes) through scipy's spectrogram equals ours
    import synergysim.emg.trials as trials

    recording, _ = make_emg(seed=4, artefact_s=12.5)
    ours = trials.locate_recording_activity(recording)
    monkeypatch.setattr(trials, "activity_spectrogram", _scipy_activity_spectrogram)
    reference = trials.locate_recording_activity(recording)
    np.testing.assert_array_equal(ours.curve, reference.curve)
    assert (ours.threshold, ours.snr_db, ours.notes) == (reference.threshold, reference.snr_db, reference.notes)
    assert ours.trials == reference.trials and len(ours.trials) == 6


def test_segments_are_zero_padded_to_a_fast_fft_length(make_emg):
    # at 1926.78 Hz a 0.25 s window is 482 = 2 x 241 samples; the FFT is 486 = 2 x 3^5 long, so the
    # grid is rate / 486, the window (and so the time grid) unchanged, and the trials still the truth
    rate = 1926.78
    assert segment_lengths(rate) == (482, 486) and segment_lengths(rate, nfft="nperseg") == (482, 482)
    assert segment_lengths(2000.0) == (500, 500)  # 2^2 x 5^3: already fast
    recording, truth = make_emg(rate_hz=rate, seed=6)
    padded = locate_recording_activity(recording)
    plain = locate_recording_activity(recording, nfft="nperseg")  # [trials] nfft = "nperseg"
    assert (padded.nperseg, padded.nfft) == (482, 486) and (plain.nperseg, plain.nfft) == (482, 482)
    np.testing.assert_allclose(np.diff(padded.frequencies_hz), rate / 486)
    np.testing.assert_allclose(np.diff(plain.frequencies_hz), rate / 482)
    np.testing.assert_array_equal(padded.times_s, plain.times_s)
    for found in (padded, plain):
        assert_matches_truth(found.trials, truth["trials"])
    # the same power per second of signal: the activity curve summed over the band, per Hz, agrees
    per_hz = [found.curve * (rate / n) for found, n in ((padded, 486), (plain, 482))]
    np.testing.assert_allclose(np.median(per_hz[0] / per_hz[1]), 1.0, atol=0.02)


@pytest.mark.parametrize("nfft", [400, "scipy", 486.0, True])
def test_an_unusable_fft_length_is_an_input_error(make_emg, nfft):
    recording, _ = make_emg(rate_hz=1926.78, seed=6, n_trials=1)
    with pytest.raises(InputError) as error:
        activity_spectrogram(recording.emg, recording.rate_hz, nfft=nfft)
    assert error.value.source == "nfft"
