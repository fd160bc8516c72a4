"""
The GA, static optimisation and the solution space, side by side
================================================================

Given the knee torque a natural (EMG-derived) pattern produces at 60° of flexion, which other
patterns produce the same torque? Three answers on the built-in knee:

- **the paper's genetic algorithm** (Feldotto et al. 2022, Sec. "Genetic Algorithms to Compute
  Optimal Muscle Activation"; pymoo): seven genes in [0, 1], the largest rescaled to 1 (the
  max-gene rule), fitness ``cos(|a_current − a_target|)`` of the angle at which the knee comes to rest
  against the natural pattern's counter torque. A few generations here; the paper ran about 20;
- **static optimisation**: the pattern of least effort Σ a² with the same torque (SLSQP);
- **the solution space**: every pattern with that torque, as the range each muscle can take and a
  uniform (hit-and-run) sample of the level set.

The torque function is synergysim's fast evaluator of the model (held to OpenSim's static
torque by tests), so each search takes well under a second.
"""

import matplotlib.pyplot as plt
import numpy as np

from synergysim.evolve import evolve_activations, solution_space
from synergysim.model import build_knee_model
from synergysim.protocol import knee_torque_function

knee = build_knee_model()
torque_function = knee_torque_function(knee)
channels = list(torque_function.channels)
natural = {"RF": 0.9, "VL": 0.7, "VM": 0.75, "ST": 0.15, "BF": 0.1, "MG": 0.1, "TA": 0.1}

ga = evolve_activations(torque_function, angle_deg=60, natural_activations=natural, solver="ga",
                        generations=10, population=40, seed=1)
target = ga.target.target_torque_nm
static = evolve_activations(torque_function, angle_deg=60, natural_activations=natural, solver="static-opt")
space = solution_space(torque_function, angle_deg=60, target_torque_nm=target,
                       natural=np.array([natural[c] for c in channels]), n_samples=400, seed=0)
print(f"target: {target:.1f} N·m at 60° (reachable {ga.target.reachable_torque_nm[0]:.0f} to "
      f"{ga.target.reachable_torque_nm[1]:.0f} N·m)")
print(f"GA: {ga.torque_nm:.1f} N·m, fitness {ga.fitness:.4f}, {ga.n_evaluations} evaluations")
print(f"static optimisation: {static.torque_nm:.1f} N·m")

# %%
# Left: the three patterns. Right: the solution space: each muscle's range (grey bar) under the
# max-gene rule and the sampled patterns (dots), with the natural pattern (black).
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
x = np.arange(len(channels))
for k, (label, values) in enumerate((("natural", [natural[c] for c in channels]), ("GA", ga.activations),
                                      ("static optimisation", static.activations))):
    axes[0].bar(x + 0.27 * (k - 1), values, width=0.27, label=label)
axes[0].set_xticks(x, channels)
axes[0].set_ylabel("activation")
axes[0].set_title(f"three patterns, {target:.0f} N·m at 60°")
axes[0].legend(fontsize=8)
samples = space.samples_max_gene if space.samples_max_gene is not None and len(space.samples_max_gene) else space.samples
for i in range(len(channels)):
    lo, hi = space.ranges_max_gene[i]
    axes[1].bar(i, hi - lo, bottom=lo, width=0.6, color="lightgrey")
    jitter = np.random.default_rng(i).uniform(-0.2, 0.2, len(samples))
    axes[1].scatter(i + jitter, samples[:, i], s=3, alpha=0.4)
axes[1].scatter(x, [natural[c] for c in channels], color="k", marker="_", s=300, label="natural")
axes[1].set_xticks(x, channels)
axes[1].set_ylabel("activation")
axes[1].set_title("the solution space (max-gene rule)")
axes[1].legend(fontsize=8)
fig.tight_layout()
