"""The activations computed recording by recording (what a study streams) equal the direct sums:
the averaged spectrum accumulated per recording, the paper's feature at every whole-Hz cut-off,
and compute_activations from the per-recording parts, which hold no signal."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from synergysim.emg.activations import activation_options, combine_activities, compute_activations, recording_activity
from synergysim.emg.features import frequency_weighted_amplitude, frequency_weighted_curve
from synergysim.emg.spectrum import amplitude_spectrum, average_spectrum, mean_of_spectrum_sums, spectrum_sum
from synergysim.errors import InputError

from .conftest import make_recording


def _segments(rng, rate_hz, lengths):
    return [rng.standard_normal(n) * 1e-4 for n in lengths]


def test_spectrum_accumulated_per_rate_equals_the_average_over_all_segments():
    rng = np.random.default_rng(3)
    fast = _segments(rng, 2000.0, (3001, 4096, 2500))
    slow = _segments(rng, 1000.0, (1800, 2049))
    grid, mean = average_spectrum(fast + slow, [2000.0] * 3 + [1000.0] * 2)
    streamed_grid, streamed = mean_of_spectrum_sums([spectrum_sum(fast, 2000.0), spectrum_sum(slow, 1000.0)])
    np.testing.assert_array_equal(streamed_grid, grid)  # cut to the lowest Nyquist (500 Hz)
    assert grid[-1] == 500.0
    np.testing.assert_allclose(streamed, mean, rtol=1e-12, atol=0)


def test_no_segment_to_average_is_an_error():
    with pytest.raises(InputError, match="no trial segments"):
        mean_of_spectrum_sums([spectrum_sum([], 2000.0)])


@pytest.mark.parametrize("n, rate", [(4000, 2000.0), (3333, 1926.0), (512, 1000.0)])
def test_feature_curve_is_the_feature_at_every_whole_hz_cutoff(n, rate):
    segment = np.random.default_rng(n).standard_normal((3, n)) * 1e-4
    cutoffs, curve = frequency_weighted_curve(segment, rate, low_hz=20.0)
    assert cutoffs[0] == 0.0 and cutoffs[1] == 1.0 and cutoffs[-1] == np.floor(rate / 2)
    for column in (21, 57, 119, 250, len(cutoffs) - 1):
        direct = frequency_weighted_amplitude(segment, rate, cutoff_hz=cutoffs[column], low_hz=20.0)
        np.testing.assert_allclose(curve[:, column], direct, rtol=1e-11, atol=0)
    assert np.all(curve[:, cutoffs < 20.0] == 0.0)
    assert np.all(np.diff(curve, axis=1) >= 0)  # a sum of non-negative terms grows with the cut-off


def _study():
    recordings = []
    for subject, angle, seed, rate in (("s1", 20.0, 1, 2000.0), ("s1", 60.0, 2, 2000.0), ("s2", 60.0, 3, 1500.0)):
        recording, _ = make_recording(subject=subject, knee_angle_deg=angle, seed=seed, rate_hz=rate, n_trials=3,
                                      trial_s=3.0, rest_s=3.0)
        recording.source = f"{subject}_{angle:g}.csv"
        recordings.append(recording)
    return recordings


@pytest.mark.parametrize("method", ["paper", "standard"])
def test_parts_combined_equal_compute_activations_and_hold_no_signal(method):
    recordings = _study()
    direct = compute_activations(recordings, method=method, n_trials=3)
    options = activation_options(method=method, n_trials=3)
    parts = [recording_activity(r, r.source, options) for r in recordings]
    combined = combine_activities(parts, options)
    np.testing.assert_array_equal(combined.table["recording"], direct.table["recording"])
    np.testing.assert_allclose(combined.table["activation"], direct.table["activation"], rtol=1e-12)
    assert combined.cutoff_hz == direct.cutoff_hz
    assert combined.notes == direct.notes
    if method == "paper":  # the cut-off of the averaged spectrum, not a given one
        assert 20.0 < combined.cutoff_hz <= 750.0
    for recording, part in zip(recordings, parts):
        part.localisation = None  # what a study keeps of a part
        assert len(pickle.dumps(part)) < 0.1 * recording.emg.nbytes


def test_a_given_cutoff_is_used_directly():
    recordings = _study()
    options = activation_options(cutoff_hz=150.0, n_trials=3)
    part = recording_activity(recordings[0], "a", options)
    assert part.spectrum is None and not part.curves
    result = combine_activities([part], options)
    assert result.cutoff_hz == 150.0
    direct = compute_activations(recordings[:1], cutoff_hz=150.0, n_trials=3)
    np.testing.assert_allclose(result.table["feature"], direct.table["feature"], rtol=1e-12)


def test_unknown_option_is_named():
    with pytest.raises(InputError) as error:
        activation_options(cutof_hz=100.0)
    assert error.value.source == "cutof_hz"


def test_each_trial_spectrum_computed_once_gives_the_same_bits():
    # recording_activity takes one spectrum per trial (all channels) for the feature curves and the
    # average spectrum; both equal, to the last bit, the sums over each channel's own 1-D spectrum
    # (the code before issue 22), with a flat channel left out of the average as before
    from synergysim.emg.filters import remove_dc

    recording, _ = make_recording(seed=8, rate_hz=1926.7822736030828, n_trials=3, trial_s=3.0, rest_s=3.0)
    recording.emg[4] = 0.0  # BF flat: in the feature table (NaN), not in the average spectrum
    options = activation_options(n_trials=3)
    part = recording_activity(recording, "r", options)
    assert part.flags["BF"] == "flat" and len(part.trials) == 3
    rate = recording.rate_hz
    emg = remove_dc(np.vstack([recording.channel(m) for m in part.muscles]))
    segments = []
    for trial in part.trials:
        first, last = int(round(trial.start_s * rate)), int(round(trial.end_s * rate))
        segments += [emg[row, first:last] for row, m in enumerate(part.muscles) if part.flags[m] != "flat"]
        np.testing.assert_array_equal(part.curves[trial.index],
                                      frequency_weighted_curve(emg[:, first:last], rate, low_hz=20.0)[1])
    grid, total, n = spectrum_sum(segments, rate)
    assert n == part.spectrum[2] == 3 * 6
    np.testing.assert_array_equal(part.spectrum[0], grid)
    np.testing.assert_array_equal(part.spectrum[1], total)


def test_a_spectrum_that_is_not_the_segments_is_an_error():
    segment = np.random.default_rng(1).standard_normal((2, 1000))
    freqs, amplitude = amplitude_spectrum(segment[:, :900], 1000.0)
    with pytest.raises(InputError) as error:
        frequency_weighted_curve(segment, 1000.0, spectrum=(freqs, amplitude))
    assert error.value.source == "spectrum"
