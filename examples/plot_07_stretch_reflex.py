"""
The stretch reflex of the closed loop
=====================================

:mod:`synergysim.closed_loop` couples a spiking spinal circuit in NEST to the OpenSim knee, both
advancing in lockstep: muscle length and lengthening speed set the Ia afferents' rates
(Prochazka & Gorassini 1998), Ia fibres excite the homonymous motoneurons and, through
Ia-inhibitory interneurons, inhibit the antagonists; motoneuron spikes set the muscles'
excitations.

A physiologist's test of that loop: hold the knee at 30° with a moderate descending drive, then
flex it quickly by 20° in 50 ms (400 °/s). The stretch of the quadriceps excites their
motoneurons within 10-20 ms (the afferent conduction delay plus the synapse), while the
semitendinosus, its antagonist, is inhibited; with the afferents cut, the stretch does nothing.
A short run (0.42 s of simulated time at 1 ms steps) for each case.
"""

import matplotlib.pyplot as plt

from synergysim.closed_loop import Perturbation, run_closed_loop
from synergysim.model import build_knee_model

knee = build_knee_model()
ONSET_S = 0.3
runs = {afferents: run_closed_loop(knee, 30.0, duration_s=0.42, drive={"extensor": 0.3, "flexor": 0.2},
                                   perturb=Perturbation(ONSET_S, 20.0, 0.05), afferents=afferents,
                                   step_ms=1.0, seed=5).result
        for afferents in (True, False)}


def pool_rate(result, muscles):
    """The mean motoneuron rate (Hz) of the pools of ``muscles`` at each step."""
    return result.mn_rate_hz[:, [result.muscle(m) for m in muscles]].mean(axis=1)


with_afferents = runs[True]
before = pool_rate(with_afferents, ("RF", "VL", "VM"))[with_afferents.window(ONSET_S - 0.1, ONSET_S)].mean()
after = pool_rate(with_afferents, ("RF", "VL", "VM"))[with_afferents.window(ONSET_S, ONSET_S + 0.05)].max()
print(f"quadriceps pool: {before:.1f} Hz before the stretch, peak {after:.1f} Hz in the 50 ms after it")

# %%
# The knee angle, the quadriceps' and the semitendinosus' pool rates, afferents on and cut.
fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
for afferents, result in runs.items():
    style = "-" if afferents else "--"
    label = "afferents on" if afferents else "afferents cut"
    axes[0].plot(result.time_s, result.knee_angle_deg, style, label=label)
    axes[1].plot(result.time_s, pool_rate(result, ("RF", "VL", "VM")), style, label=label)
    axes[2].plot(result.time_s, pool_rate(result, ("ST",)), style, label=label)
axes[0].set_ylabel("knee flexion (deg)")
axes[1].set_ylabel("quadriceps MN rate (Hz)")
axes[2].set_ylabel("semitendinosus MN rate (Hz)")
axes[2].set_xlabel("time (s)")
for ax in axes:
    ax.axvline(ONSET_S, color="grey", lw=0.8)
    ax.set_xlim(0.15, 0.42)
axes[0].legend(fontsize=8)
fig.suptitle("a 20° stretch in 50 ms at 30° of flexion")
fig.tight_layout()
