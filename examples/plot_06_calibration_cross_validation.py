"""
Calibration with leave-one-angle-out cross-validation
=====================================================

When a study records the dynamometer's torque, synergysim fits each subject's leg to it
(:mod:`synergysim.calibration`): strength scales per muscle group, optimal fibre and tendon slack
lengths, a gain per EMG channel and the EMG-to-activation shape factor (Lloyd & Besier 2003),
each within published bounds. Whether the calibrated leg predicts what it was not fitted to is
what leave-one-angle-out cross-validation asks: each knee angle in turn is held out, a fresh leg
is fitted to the other angles, and its OpenSim torque at the held-out trials is compared with the
measured torque, beside the uncalibrated (generic) model's.

The study here is synthetic (:func:`~synergysim.simulation.write_study` with ``with_torque=True``):
one subject, 4 angles × 6 contractions, whose dynamometer torque was computed by OpenSim on a
hidden leg, stronger or weaker than the generic one.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

import synergysim as ss
from synergysim.calibration import calibrate, calibration_trials, cross_validate
from synergysim.model import build_knee_model
from synergysim.simulation import write_study

folder = Path(tempfile.mkdtemp())
write_study(folder / "study", subjects=1, angles=(0, 30, 60, 90), trials=6, seed=11, rest_s=2.0, trial_s=1.5,
            with_torque=True)
# The run's tables (trials with the measured torque, activations); calibration is done below by hand.
result = ss.run_study(folder / "study", {"evolve": {"solver": "static-opt"}, "calibration": {"enabled": "off"}},
                      out=folder / "out", progress="none")

knee = build_knee_model()
data = calibration_trials(result.tables["activations"], result.tables["trials"], subject="p1")
leg = calibrate(knee, data)
parameters = pd.DataFrame(leg.parameters)
print(parameters[[c for c in ("name", "value", "ci95", "sd", "low", "high", "identified") if c in parameters]].to_string())
print("fit (OpenSim):", {k: round(v, 3) for k, v in leg.fit.items() if isinstance(v, float)})

# %%
# Leave-one-angle-out: every trial predicted by a leg that never saw its angle.
predictions, metrics = cross_validate(knee, data, "leave-one-angle-out")
print(f"held-out R² {metrics['r2']:.3f}, RMSE {metrics['rmse_nm']:.1f} N·m ({metrics['rmse_pct']:.1f} % of peak); "
      f"generic model R² {metrics['generic']['r2']:.3f}, RMSE {metrics['generic']['rmse_nm']:.1f} N·m")

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
low = min(predictions["measured_nm"].min(), predictions["generic_nm"].min())
high = max(predictions["measured_nm"].max(), predictions["predicted_nm"].max())
axes[0].plot([low, high], [low, high], color="grey", lw=0.8)
axes[0].scatter(predictions["measured_nm"], predictions["generic_nm"], s=14, color="tab:grey", label="generic model")
for angle, part in predictions.groupby("knee_angle_deg"):
    axes[0].scatter(part["measured_nm"], part["predicted_nm"], s=16, label=f"held out: {angle:.0f}°")
axes[0].set_xlabel("measured torque (N·m)")
axes[0].set_ylabel("predicted torque (N·m)")
axes[0].legend(fontsize=7)
axes[0].set_title("leave-one-angle-out")
scales = parameters[parameters["name"].str.startswith(("strength:", "optimal_fiber_length:", "tendon_slack"))]
axes[1].barh(scales["name"], scales["value"] - 1.0, left=1.0,
             color=["tab:green" if ok else "lightgrey" for ok in scales.get("identified", [True] * len(scales))])
axes[1].axvline(1.0, color="k", lw=0.8)
axes[1].set_xlabel("fitted scale (1 = generic)")
axes[1].set_title("green: identified by the torques", fontsize=9)
axes[1].tick_params(axis="y", labelsize=7)
fig.tight_layout()
