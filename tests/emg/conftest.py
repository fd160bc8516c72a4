"""A small local EMG generator (used where the project-wide synthetic study is not needed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfilt

from synergysim.recording import Recording

MUSCLES = ("RF", "VL", "VM", "ST", "BF", "MG", "TA")


def make_recording(*, rate_hz=2000.0, n_trials=6, trial_s=5.0, rest_s=5.0, lead_s=3.0, efforts=None,
                   activations=None, line_uv=20.0, noise_uv=3.0, artefact_s=None, gain_uv=300.0, seed=0,
                   subject="s1", knee_angle_deg=60.0, muscles=MUSCLES):
    """Recording with ``n_trials`` contractions; returns (Recording, truth dict)."""
    rng = np.random.default_rng(seed)
    efforts = np.ones(n_trials) if efforts is None else np.asarray(efforts, float)
    base = {"RF": 0.9, "VL": 1.0, "VM": 0.95, "ST": 0.12, "BF": 0.1, "MG": 0.06, "TA": 0.05}
    activations = base if activations is None else activations
    duration = lead_s + n_trials * trial_s + max(n_trials - 1, 0) * rest_s + lead_s
    n = int(duration * rate_hz)
    t = np.arange(n) / rate_hz
    sos = butter(4, [20, 450], btype="bandpass", fs=rate_hz, output="sos")
    trials = []
    emg = np.zeros((len(muscles), n))
    for i in range(n_trials):
        start = lead_s + i * (trial_s + rest_s)
        end = start + trial_s
        trials.append({"index": i + 1, "start_s": start, "end_s": end, "centre_s": (start + end) / 2,
                       "effort": float(efforts[i]),
                       "activations": {m: float(np.clip(activations[m] * efforts[i] * (1 + 0.05 * rng.standard_normal()), 0, 1))
                                       for m in muscles}})
    for row, muscle in enumerate(muscles):
        amplitude = np.zeros(n)
        for trial in trials:
            ramp = np.clip(np.minimum(t - trial["start_s"], trial["end_s"] - t) / 0.3, 0, 1)
            amplitude = np.maximum(amplitude, trial["activations"][muscle] * ramp)
        carrier = sosfilt(sos, rng.standard_normal(n))
        carrier /= carrier.std()
        emg[row] = (gain_uv * amplitude * carrier + noise_uv * rng.standard_normal(n)) * 1e-6
        emg[row] += line_uv * 1e-6 * np.sin(2 * np.pi * 50 * t + rng.uniform(0, 2 * np.pi))
    artefacts = []
    if artefact_s is not None:
        k = int(artefact_s * rate_hz)
        emg[0, k:k + int(0.02 * rate_hz)] += 3e-3
        artefacts.append({"muscle": muscles[0], "time_s": artefact_s})
    rec = Recording(emg=emg, rate_hz=rate_hz, muscles=muscles, subject=subject, knee_angle_deg=knee_angle_deg,
                    position="Supine", format="synthetic")
    return rec, {"trials": trials, "artefacts": artefacts}


@pytest.fixture
def make_emg():
    """The local generator :func:`make_recording` (a factory: call it with its keywords)."""
    return make_recording
