"""
Calibration: the parameters, their intervals, and leave-one-angle-out
=====================================================================

When a study records the dynamometer's torque, synergysim fits each subject's leg to it
(:mod:`synergysim.calibration`): strength scales of the muscle groups the trials load, optimal
fibre and tendon slack length scales, EMG gains and the EMG-to-activation shape factor A (Lloyd &
Besier 2003), each within published bounds. Which of them are fitted is chosen from what the
trials can support (``[calibration] parameters = "auto"``), and each fitted parameter comes with
a 95 % interval and a verdict, ``identified`` or not (:doc:`../guide/calibration`).

Whether the calibrated leg predicts what it was not fitted to is what leave-one-angle-out
cross-validation asks: each knee angle in turn is held out, a fresh leg is fitted to the other
angles, and its OpenSim torque at the held-out trials is compared with the measured torque,
beside the uncalibrated (generic) model's.

The study here is synthetic (:func:`~synergysim.simulation.write_study` with ``with_torque=True``):
one subject, 4 angles × 6 contractions, whose dynamometer torque was computed by OpenSim on a
hidden leg, stronger than the generic one and with its own fibre and tendon lengths, which
``ground_truth.json`` gives.
"""

import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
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
leg = calibrate(knee, data)  # parameters="auto": the set the trials support
print("set fitted:", leg.parameter_set)
print("why:", leg.parameter_set_reason)
print("fit (OpenSim):", {k: round(v, 3) for k, v in leg.fit.items() if isinstance(v, float)})

# %%
# Each fitted parameter, its 95 % interval and whether the torques identify it
# ----------------------------------------------------------------------------
# The interval comes from the fit's curvature (the Jacobian of the trials' torques and the
# regularising widths, a t quantile, clipped to the bounds). ``identified`` asks for an interval
# whose half-width is at most 10 % of the value, a value off its bounds, and no confounding
# partner. The hidden leg's values are beside them: the lengths are comparable, the strength is
# not, since it is relative to the study's EMG normalisation (activation = EMG over the subject's
# reference trial), while the hidden strength multiplies the true activations.
hidden = json.loads((folder / "study" / "ground_truth.json").read_text())["legs"]["p1"]["parameters"]
parameters = pd.DataFrame(leg.parameters)
parameters["hidden"] = [hidden[row.kind]["quadriceps"] if row.kind in ("optimal_fiber_length", "tendon_slack_length")
                        and row.name.endswith(":quadriceps") else np.nan for row in parameters.itertuples()]
shown = ["name", "value", "ci95_low", "ci95_high", "identified", "bound_hit", "confounded_with", "hidden"]
with pd.option_context("display.width", 200, "display.precision", 3):
    print(parameters[shown].to_string(index=False))
print("strength relative to:", parameters.loc[parameters["kind"] == "strength", "relative_to"].iloc[0])
print(f"hidden strength (of the true activations): {hidden['strength']['quadriceps']:.3f}")

# %%
# The quadriceps' strength trades off with the VL and VM gains: more strength and less gain give
# the same torques. Such a set is reported with the combination of its parameters that the
# torques do fix, a product of powers with its own, much narrower, interval.
for pair in leg.confounded:
    print(pair["text"])

# %%
# Leave-one-angle-out: every trial predicted by a leg that never saw its angle.
predictions, metrics = cross_validate(knee, data, "leave-one-angle-out")
print(f"held-out R² {metrics['r2']:.3f}, RMSE {metrics['rmse_nm']:.1f} N·m ({metrics['rmse_pct']:.1f} % of peak); "
      f"generic model R² {metrics['generic']['r2']:.3f}, RMSE {metrics['generic']['rmse_nm']:.1f} N·m")

fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), width_ratios=(1, 1.15))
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

# The scale factors (1 = generic) with their intervals, and each confounded set's combination.
scales = parameters[parameters["kind"] != "shape_factor"]
rows = [(r.name, r.value, r.ci95_low, r.ci95_high, "tab:green" if r.identified else "tab:grey", r.hidden)
        for r in scales.itertuples()]
for pair in leg.confounded:
    label = " × ".join(name.replace("emg_gain:", "") + ("" if exponent == 1 else f"^{exponent:.2f}")
                       for name, exponent in zip(pair["parameters"], pair["combination"]["exponents"]))
    rows.append((label, pair["combination"]["value"], *pair["combination"]["ci95"], "tab:blue", np.nan))
for y, (name, value, lo, hi, colour, truth) in enumerate(rows):
    axes[1].errorbar(value, y, xerr=[[value - lo], [hi - value]], fmt="o", color=colour, capsize=3)
    if np.isfinite(truth):
        axes[1].plot(truth, y, "kx", ms=7)
axes[1].set_yticks(range(len(rows)), [row[0] for row in rows], fontsize=7)
axes[1].invert_yaxis()
axes[1].axvline(1.0, color="k", lw=0.6)
axes[1].set_xlabel("fitted scale and 95 % interval (1 = generic)")
axes[1].set_title("green identified, grey not, blue a confounded set's combination; × hidden", fontsize=8)
fig.tight_layout()
