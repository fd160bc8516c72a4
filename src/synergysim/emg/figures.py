"""Figures of the EMG analysis (matplotlib). Each function returns a :class:`matplotlib.figure.Figure`
built without pyplot (no global state, no GUI backend); save it with ``fig.savefig("x.png")``.

The paper's Fig. 5 (the activity spectrogram, the activity curve with its threshold, the raw EMG
with trial spans and centres), Fig. 6 (the averaged spectrum with the cut-off) and Fig. 8 (the
muscle-angle correlations per subject).
"""

from __future__ import annotations

import numpy as np


def _figure(width=8.0, height=4.0):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def plot_activity_spectrogram(localisation, *, title: str | None = None):
    """The summed activity spectrogram (dB) of a :class:`~synergysim.emg.trials.Localisation`."""
    fig = _figure()
    ax = fig.add_subplot()
    power = np.maximum(localisation.spectrogram, np.finfo(float).tiny)
    mesh = ax.pcolormesh(localisation.times_s, localisation.frequencies_hz, 10 * np.log10(power), shading="auto",
                         cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="power (dB re 1 V²/Hz)")
    ax.set(xlabel="time (s)", ylabel="frequency (Hz)", title=title or "Activity spectrogram (summed over muscles)")
    return fig


def plot_activity_curve(localisation, *, title: str | None = None):
    """The activity curve, its threshold (a horizontal line, label "threshold") and the events."""
    fig = _figure()
    ax = fig.add_subplot()
    ax.semilogy(localisation.times_s, localisation.curve, color="0.2", lw=1, label="activity")
    ax.axhline(localisation.threshold, color="tab:red", ls="--", label="threshold")
    if localisation.events.any():
        ax.plot(localisation.times_s[localisation.events], localisation.curve[localisation.events], ".",
                color="tab:orange", ms=3, label="events")
    for trial in localisation.trials:
        ax.axvspan(trial.start_s, trial.end_s, color="tab:blue", alpha=0.1)
    ax.set(xlabel="time (s)", ylabel="summed power (V²/Hz)",
           title=title or f"Activity curve (SNR {localisation.snr_db:.1f} dB, {len(localisation.trials)} trials)")
    ax.legend(loc="upper right")
    return fig


def plot_trials(recording, trials, *, title: str | None = None):
    """The raw EMG (mV, one colour per muscle) with trial spans (vertical lines) and centres (crosses)."""
    fig = _figure(9.0, 4.0)
    ax = fig.add_subplot()
    t = recording.times()
    step = max(1, recording.n_samples // 20000)
    for muscle, channel in zip(recording.muscles, recording.emg):
        ax.plot(t[::step], 1e3 * channel[::step], lw=0.5, label=muscle)
    top = 1e3 * np.max(np.abs(recording.emg)) if recording.emg.size else 1.0
    for trial in trials:
        ax.axvline(trial.start_s, color="k", lw=1)
        ax.axvline(trial.end_s, color="k", lw=1)
        ax.plot([trial.centre_s], [top], "kx", ms=8)
    ax.set(xlabel="time (s)", ylabel="EMG (mV)",
           title=title or f"Trials: {len(trials)} ({recording.source or recording.subject or ''})")
    ax.legend(loc="upper right", ncol=min(7, len(recording.muscles)), fontsize="small")
    return fig


def plot_spectrum_cutoff(cutoff, *, title: str | None = None):
    """The averaged spectrum (a :class:`~synergysim.emg.spectrum.CutoffResult`) with the cut-off
    (vertical line, label "cut-off") and the amplitude threshold, beside the amplitude histogram
    and its fitted binomial envelope."""
    fig = _figure(10.0, 4.0)
    ax, hist_ax = fig.subplots(1, 2, width_ratios=(2, 1))
    ax.plot(cutoff.frequencies_hz, cutoff.amplitude, color="0.2", lw=1)
    ax.axvline(cutoff.cutoff_hz, color="tab:red", ls="--", label=f"cut-off {cutoff.cutoff_hz:.0f} Hz")
    ax.axhline(cutoff.threshold, color="tab:orange", ls=":", label="threshold")
    ax.set(xlabel="frequency (Hz)", ylabel="mean amplitude (V/√Hz)", title=title or "Averaged trial spectrum")
    ax.legend()
    centres = (cutoff.bin_edges[:-1] + cutoff.bin_edges[1:]) / 2
    hist_ax.bar(centres, cutoff.counts, width=np.diff(cutoff.bin_edges), color="0.7", label="frequencies")
    hist_ax.plot(centres, cutoff.envelope, color="tab:blue", label="binomial fit")
    hist_ax.axvline(cutoff.threshold, color="tab:orange", ls=":")
    hist_ax.set(xlabel="amplitude (V/√Hz)", ylabel="count", yscale="symlog", title="Amplitude histogram")
    hist_ax.legend()
    return fig


def plot_muscle_angle_correlations(correlations, *, title: str | None = None):
    """Bars of Pearson r per muscle for each subject (and "pooled"), from
    :func:`~synergysim.emg.analysis.muscle_angle_correlations`."""
    fig = _figure(9.0, 4.0)
    ax = fig.add_subplot()
    subjects = list(dict.fromkeys(correlations["subject"]))
    muscles = list(dict.fromkeys(correlations["muscle"]))
    width = 0.8 / max(1, len(subjects))
    x = np.arange(len(muscles))
    for i, subject in enumerate(subjects):
        part = correlations[correlations["subject"] == subject].set_index("muscle").reindex(muscles)
        ax.bar(x + (i - (len(subjects) - 1) / 2) * width, part["r"].to_numpy(float), width, label=str(subject))
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, muscles)
    ax.set(ylim=(-1, 1), ylabel="Pearson r (activation vs knee angle)", title=title or "Muscle-angle correlations")
    ax.legend(fontsize="small", ncol=min(6, len(subjects)))
    return fig
