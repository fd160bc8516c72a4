"""
Read a recording and localise its trials
========================================

The paper localises the contractions of a recording from the EMG alone (Feldotto et al. 2022,
Sec. 4.1.1): a spectrogram per muscle, summed into one activity curve, a threshold set by the
signal-to-noise ratio, then K-means on the active times. Here that runs on a real file the
repository carries: the UCI "EMG dataset in Lower Limb" (Sanchez & Sotelo, CC BY 4.0), a seated
subject extending the knee (``3Asen.txt``: rectus femoris, biceps femoris, vastus medialis and
semitendinosus in mV, a knee goniometer in degrees, 1000 Hz).

The reader returns one :class:`~synergysim.recording.Recording` whatever the format: EMG in
volts, the goniometer as an auxiliary signal in degrees of knee flexion (0 = straight).
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import synergysim as ss
from synergysim.emg import locate_recording_activity

# The data live in the repository's tests/data (sphinx-gallery runs an example from its folder).
try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:
    ROOT = Path.cwd().parent
DATA = ROOT / "tests" / "data" / "uci_lower_limb"

recording = ss.read(DATA / "3Asen.txt")
print(recording.summary())

# %%
# Localise the trials
# -------------------
# ``n_trials="auto"`` lets the localisation choose the count (the paper's study had six per
# recording). :func:`~synergysim.emg.locate_recording_activity` returns everything it computed:
# the summed spectrogram, the activity curve and its threshold, and the trials.
found = locate_recording_activity(recording, n_trials="auto")
for trial in found.trials:
    print(f"trial {trial.index}: {trial.start_s:6.2f}-{trial.end_s:6.2f} s")
print(f"SNR {found.snr_db:.1f} dB, method: {found.method}")

# %%
# The figure: the raw EMG with the trials, the activity curve, and the knee angle, which the
# localisation never saw: each trial falls on a leg extension (a low flexion angle).
fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
t = np.arange(recording.n_samples) / recording.rate_hz
step_mv = 2.5 * np.percentile(np.abs(recording.emg), 99.9) * 1e3  # one channel above the other
for i, muscle in enumerate(recording.muscles):
    axes[0].plot(t, recording.emg[i] * 1e3 + step_mv * i, lw=0.4, label=muscle)
axes[0].set_ylabel("EMG (mV, offset)")
axes[0].legend(loc="upper right", ncol=4, fontsize=8)
axes[1].plot(found.times_s, found.curve, color="k", lw=0.8)
axes[1].axhline(found.threshold, color="tab:red", ls="--", label="threshold")
axes[1].set_ylabel("activity curve")
axes[1].legend(loc="upper right", fontsize=8)
angle = recording.aux["knee_angle"]
axes[2].plot(np.arange(angle.data.size) / angle.rate_hz, angle.data, color="tab:green")
axes[2].set_ylabel("knee flexion (deg)")
axes[2].set_xlabel("time (s)")
for ax in axes:
    for trial in found.trials:
        ax.axvspan(trial.start_s, trial.end_s, color="tab:orange", alpha=0.2)
fig.suptitle("3Asen.txt (UCI, CC BY 4.0): trials localised from the EMG")
fig.tight_layout()
