"""
The torque of a pattern on a user model
=======================================

synergysim drives any OpenSim model. Here a "user model" is made through the OpenSim API from the
built-in knee (gait2392's whole knee, Thelen2003 muscles): the muscles renamed in the style of
Rajagopal et al. (2016) (``recfem_r``, ``vaslat_r``, ...) and the quadriceps made 30 % stronger
(a larger maximal isometric force), as a subject-specific model might be. Loaded with
:func:`~synergysim.model.load_model`, its muscles are found by name whatever the naming style, and
the seven EMG channels drive them through the channel → muscle map
(:mod:`synergysim.model.muscle_map`). The knee torque of one activation pattern is then computed
by OpenSim's static equilibrium (:func:`~synergysim.protocol.isometric_knee_torque`) on both
models, over the knee's range. Torques are in N·m, extension positive; angles in degrees of
flexion.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import opensim

from synergysim.model import build_knee_model, load_model
from synergysim.protocol import isometric_knee_torque

opensim.Logger.setLevelString("Off")
folder = Path(tempfile.mkdtemp())
knee = build_knee_model()
generic = knee.export(folder / "knee.osim")

# %%
# Make the user model through the OpenSim API.
RENAME = {"rect_fem_r": "recfem_r", "vas_lat_r": "vaslat_r", "vas_med_r": "vasmed_r", "vas_int_r": "vasint_r",
          "semiten_r": "semiten_r", "bifemlh_r": "bflh_r", "bifemsh_r": "bfsh_r", "med_gas_r": "gasmed_r",
          "lat_gas_r": "gaslat_r", "tib_ant_r": "tibant_r"}
model = opensim.Model(str(generic))
muscles = model.updMuscles()
for i in range(muscles.getSize()):
    muscle = muscles.get(i)
    old = muscle.getName()
    if old in ("rect_fem_r", "vas_lat_r", "vas_med_r", "vas_int_r"):
        muscle.setMaxIsometricForce(1.3 * muscle.getMaxIsometricForce())
    if old in RENAME:
        muscle.setName(RENAME[old])
model.finalizeConnections()
model.setName("stronger_quadriceps")
user_path = folder / "stronger_quadriceps.osim"
model.printToXML(str(user_path))

user = load_model(user_path)
for line in user.muscle_map.describe():
    print(line)

# %%
# The pattern's torque over the knee's range on both models, and each muscle's share at 60°.
pattern = {"RF": 1.0, "VL": 0.8, "VM": 0.9, "ST": 0.1, "BF": 0.1, "MG": 0.0, "TA": 0.0}
angles = np.arange(0, 101, 10)
torques = {name: [isometric_knee_torque(m, a, pattern, include_gravity=False).knee_torque_nm for a in angles]
           for name, m in (("built-in knee", knee), ("user model", user))}
at60 = isometric_knee_torque(user, 60, pattern, include_gravity=False)
print(f"60°: built-in {torques['built-in knee'][6]:.1f} N·m, user model {at60.knee_torque_nm:.1f} N·m")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
for name, values in torques.items():
    axes[0].plot(angles, values, "o-", label=name)
axes[0].set_xlabel("knee flexion (deg)")
axes[0].set_ylabel("knee torque (N·m, extension +)")
axes[0].legend()
shares = sorted(((m.muscle, m.torque_nm) for m in at60.muscles), key=lambda item: item[1])
axes[1].barh([name for name, _ in shares], [value for _, value in shares], color="tab:purple")
axes[1].axvline(0, color="grey", lw=0.6)
axes[1].set_xlabel("torque at 60° (N·m)")
axes[1].set_title("user model: each muscle's torque")
fig.tight_layout()
