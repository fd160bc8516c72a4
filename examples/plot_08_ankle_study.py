"""
A study on another joint: the ankle
===================================

Everything above was the knee, the paper's joint. The same pipeline runs about any rotational
coordinate (:mod:`synergysim.task`): here a synthetic plantarflexion study of the built leg's
ankle, with the medial and lateral gastrocnemii (MG, LG) and the tibialis anterior (TA), at 30°
of plantarflexion (−30°: the ankle's positive angle is dorsiflexion) and 10° of dorsiflexion.

:func:`~synergysim.simulation.write_study` writes the recordings (Leeds CSV layout) and their
ground truth; :func:`~synergysim.study.run_study` runs the whole pipeline with ``[model] joint =
"ankle"``. Every output says which joint and which direction is positive: here the torque is in
N·m, plantarflexion positive.
"""

import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import synergysim as ss
from synergysim.simulation import task_channel_patterns, write_study
from synergysim.task import make_task

folder = Path(tempfile.mkdtemp())
channels = ["MG", "LG", "TA"]
task = make_task("ankle", channels=channels)  # plantarflexion, the ankle's default task
print(task.conventions())
# The task's agonists (MG, LG) are planted active and falling with dorsiflexion; TA weak.
write_study(folder / "study", subjects=1, angles=(-30, 10), trials=3, seed=5, rest_s=2.0, trial_s=2.0,
            joint="ankle", channels=task_channel_patterns(task))
config = {"model": {"joint": "ankle", "channels": channels}, "trials": {"n_trials": 3},
          "evolve": {"generations": 5, "population": 16}}
result = ss.run_study(folder / "study", config, out=folder / "out", progress="none")
provenance = json.loads((folder / "out" / "provenance.json").read_text())
print("joint:", provenance["model"]["joint"], "| positive:", provenance["model"]["positive"])

torques = result.tables["torques"]
evolved = result.tables["evolved"]
print(torques[["recording", "trial", "knee_angle_deg", "muscle_torque_nm"]].to_string(index=False))

# %%
# Left: each trial's ankle torque. Right: one trial's natural (EMG-derived) activations beside the
# GA's pattern with the same plantarflexion torque. (``knee_angle_deg`` is the name the tables
# keep for the joint's angle.)
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
for angle, part in torques.groupby("knee_angle_deg"):
    axes[0].plot(part["trial"], part["muscle_torque_nm"], "o-", label=f"{angle:+.0f}°")
axes[0].set_xticks(sorted(torques["trial"].unique()))
axes[0].set_xlabel("trial")
axes[0].set_ylabel("ankle torque (N·m, plantarflexion +)")
axes[0].legend(title="ankle angle", fontsize=8)
# The evolved table has, per trial, run and channel, the natural and the evolved activation.
first = evolved.iloc[0]
trial = evolved[(evolved["recording"] == first["recording"]) & (evolved["trial"] == first["trial"])
                & (evolved["run"] == first["run"])].set_index("muscle").loc[channels]
x = np.arange(len(channels))
axes[1].bar(x - 0.2, trial["natural"], width=0.4, label="natural (EMG)")
axes[1].bar(x + 0.2, trial["evolved"], width=0.4, label=f"evolved ({first['solver']})")
axes[1].set_xticks(x, channels)
axes[1].set_ylabel("activation")
axes[1].set_title(f"{first['recording']}, trial {first['trial']}", fontsize=9)
axes[1].legend(fontsize=8)
fig.tight_layout()
