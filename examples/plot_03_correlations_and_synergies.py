"""
Muscle-angle correlations and muscle synergies
==============================================

Two analyses of the trial activations:

- how each muscle's activation changes with the knee angle: Pearson's r per subject and pooled
  (:func:`~synergysim.emg.muscle_angle_correlations`; Feldotto et al. 2022, Sec. "Results: EMG
  Data Analysis", found RF, VL and VM inversely correlated with the angle);
- which groups of muscles work together: non-negative matrix factorisation (scikit-learn's NMF)
  of the trials × muscles matrix, the number of synergies the fewest whose variance accounted
  for (VAF, uncentred) reaches 90 % (:func:`~synergysim.synergies.sweep_synergies`).

The synthetic study below plants, per subject, a level at 0° and a slope per 90° of flexion for
each muscle: the quadriceps' activations fall with flexion (slopes −0.55 to −0.25), which the
correlations find.
"""

import matplotlib.pyplot as plt
import numpy as np

from synergysim.emg import activation_matrix, compute_activations, muscle_angle_correlations
from synergysim.simulation import synthetic_study
from synergysim.synergies import sweep_synergies

study, truth = synthetic_study(subjects=3, angles=(0, 30, 60, 90), trials=3, seed=2, trial_s=3.0, rest_s=2.5)
activations = compute_activations(study, method="paper", n_trials=3)
correlations = muscle_angle_correlations(activations.table)
pooled = correlations[correlations["subject"] == "pooled"].set_index("muscle")
print(pooled[["r", "p", "n"]].round(3))

# %%
# The planted slopes beside the measured r: a negative slope should give a negative r.
for muscle in truth["muscles"]:
    slopes = [s["slope_per_90deg"][muscle] for s in truth["subjects"]]
    print(f"{muscle}: planted slope per 90° {np.mean(slopes):+.2f}, pooled r {pooled.loc[muscle, 'r']:+.2f}")

# %%
# Synergies of the trial activations (one row per recording and trial).
X = activation_matrix(activations.table)
synergies = sweep_synergies(X, max_synergies=4)
print(f"{synergies.n_synergies} synergies reach VAF ≥ 90 %: VAF {synergies.vaf:.3f}")

fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), gridspec_kw={"width_ratios": [1.2, 1, 1.4]})
muscles = list(pooled.index)
per_subject = correlations[correlations["subject"] != "pooled"]
for i, (subject, part) in enumerate(per_subject.groupby("subject")):
    part = part.set_index("muscle").loc[muscles]
    axes[0].bar(np.arange(len(muscles)) + 0.25 * (i - 1), part["r"], width=0.25, label=subject)
axes[0].plot(np.arange(len(muscles)), pooled["r"], "k_", ms=14, mew=2, label="pooled")
axes[0].set_xticks(range(len(muscles)), muscles)
axes[0].axhline(0, color="grey", lw=0.6)
axes[0].set_ylabel("Pearson r with knee flexion")
axes[0].legend(fontsize=7)
curve = synergies.vaf_by_rank
axes[1].plot(curve["n_synergies"], curve["vaf"], "o-")
axes[1].axhline(0.9, color="tab:red", ls="--", lw=0.8)
axes[1].set_xlabel("number of synergies")
axes[1].set_ylabel("VAF")
width = 0.8 / synergies.n_synergies
for k, weights in enumerate(synergies.weights):
    axes[2].bar(np.arange(len(synergies.muscles)) + width * (k - (synergies.n_synergies - 1) / 2), weights,
                width=width, label=f"synergy {k + 1}")
axes[2].set_xticks(np.arange(len(synergies.muscles)), synergies.muscles)
axes[2].set_ylabel("weight (unit-norm)")
axes[2].legend(fontsize=7)
fig.tight_layout()
