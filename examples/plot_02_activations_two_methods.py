"""
Activations by the paper's method and by the standard one
=========================================================

Two ways from surface EMG to an activation per muscle and trial:

- **the paper's** (Feldotto et al. 2022, Sec. 4.1.2): one cut-off frequency for the whole study,
  found from the averaged amplitude spectrum; each trial's feature is the frequency-weighted
  amplitude sum ``F = Σ f·|V(f)|`` below it; every muscle is normalised to the rectus femoris
  (RF), once per subject;
- **the standard one** (SENIAM-style; Hermens et al. 2000, Merletti & Di Torino 1999): band-pass
  20-450 Hz, rectify, a 6 Hz linear envelope, the RMS over the trial, and a reference per muscle
  (the subject's largest).

A small synthetic study (2 subjects × 4 knee angles × 3 contractions, written in memory with its
ground truth) shows what each gives. The planted activations are fractions of each muscle's
maximal activation. Normalised to RF, the paper's method keeps the muscles' relative levels: the
weak hamstrings stay weak. Without a maximal voluntary contraction (``mvc=``), the standard
method's reference is each muscle's largest trial, so a muscle that is never strongly active comes
out near 1: its activations are relative to itself only.
"""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from synergysim.emg import compute_activations
from synergysim.simulation import synthetic_study

study, truth = synthetic_study(subjects=2, angles=(0, 30, 60, 90), trials=3, seed=1, trial_s=3.0, rest_s=2.5)
paper = compute_activations(study, method="paper", n_trials=3)
standard = compute_activations(study, method="standard", n_trials=3)
print(f"the study-wide cut-off: {paper.cutoff_hz:.0f} Hz")

# %%
# The planted activations, one row per recording, trial and muscle.
rows = [{"subject": rec["subject"], "knee_angle_deg": float(rec["knee_angle_deg"]), "trial": trial["index"],
         "muscle": muscle, "true": value}
        for rec in truth["recordings"] for trial in rec["trials"] for muscle, value in trial["activations"].items()]
planted = pd.DataFrame(rows)
keys = ["subject", "knee_angle_deg", "trial", "muscle"]
both = planted.merge(paper.table[keys + ["activation"]].rename(columns={"activation": "paper"}), on=keys)
both = both.merge(standard.table[keys + ["activation"]].rename(columns={"activation": "standard"}), on=keys)
print(both.groupby("muscle")[["true", "paper", "standard"]].mean().round(2))

# %%
# Left: the averaged spectrum and the cut-off the paper's heuristic chose. Middle and right: each
# method's activation against the planted one (one dot per trial and muscle).
cut = paper.cutoff
fig, axes = plt.subplots(1, 3, figsize=(11, 3.6))
axes[0].semilogy(cut.frequencies_hz, cut.amplitude, lw=0.8)
axes[0].axvline(cut.cutoff_hz, color="tab:red", ls="--", label=f"cut-off {cut.cutoff_hz:.0f} Hz")
axes[0].set_xlim(0, 500)
shown = cut.amplitude[(cut.frequencies_hz >= 20) & (cut.frequencies_hz <= 500)]
axes[0].set_ylim(shown.min() / 2, shown.max() * 2)
axes[0].set_xlabel("frequency (Hz)")
axes[0].set_ylabel("amplitude (V/√Hz)")
axes[0].legend(fontsize=8)
for ax, method in zip(axes[1:], ("paper", "standard")):
    for muscle, part in both.groupby("muscle"):
        ax.scatter(part["true"], part[method], s=10, label=muscle)
    ax.plot([0, 1], [0, 1], color="grey", lw=0.8)
    pooled = np.corrcoef(both["true"], both[method])[0, 1]
    within = np.mean([np.corrcoef(part["true"], part[method])[0, 1] for _, part in both.groupby("muscle")])
    ax.set_title(f"{method}: r {pooled:.2f} pooled, {within:.2f} within muscles", fontsize=10)
    ax.set_xlabel("planted activation")
    ax.set_ylabel("estimated activation")
axes[2].legend(fontsize=7, ncol=2)
fig.tight_layout()
