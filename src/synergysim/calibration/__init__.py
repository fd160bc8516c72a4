"""Torques checked against the dynamometer: measured torque, per-subject calibration, validation.

- :mod:`~synergysim.calibration.measured`: each trial's measured plateau torque (rest baseline
  removed) and knee angle, with flags (unscaled, saturated, flat, flexion-positive);
- :mod:`~synergysim.calibration.parameters`: what is fitted (strength, optimal fibre and tendon
  slack length scales, EMG gains and the shape factor A) within published bounds;
- :mod:`~synergysim.calibration.evaluator`: the scaled leg's torque in numpy, held to OpenSim;
- :mod:`~synergysim.calibration.fit`: the per-subject fit (scipy ``least_squares``) of the
  parameter set the trials support (:func:`~synergysim.calibration.fit.choose_parameters`), each
  parameter's 95 % interval from the fit's curvature and whether the torques identify it (or trade
  it off with another), re-checked with OpenSim, and the calibrated ``.osim``;
- :mod:`~synergysim.calibration.validation`: leave-one-angle-out and leave-one-trial-out
  cross-validation beside the uncalibrated model;
- :mod:`~synergysim.calibration.normative`: no dynamometer, the maximal torque-angle curve fitted
  to normative per-kg values (Šarabon et al. 2021).

The package sees tables, recordings and the model, never files of a study (see
:mod:`synergysim.study.calibration` for the study-level run).
"""

from __future__ import annotations

from synergysim.calibration.fit import (
    PARAMETER_SETS, Calibration, CalibrationTrials, active_torques, calibrate, calibration_trials, choose_parameters,
    fit_metrics,
)
from synergysim.calibration.measured import METHOD_TEXT, TorqueMeasurement, measure_trials, measurement_rows
from synergysim.calibration.normative import calibrate_normative, normative_targets
from synergysim.calibration.parameters import BOUNDS, MUSCLE_GROUPS, activation_from_emg, parameter_set
from synergysim.calibration.validation import CV_SCHEMES, cross_validate

__all__ = [
    "BOUNDS", "CV_SCHEMES", "Calibration", "CalibrationTrials", "METHOD_TEXT", "MUSCLE_GROUPS", "PARAMETER_SETS",
    "TorqueMeasurement", "activation_from_emg", "active_torques", "calibrate", "calibrate_normative",
    "calibration_trials", "choose_parameters",
    "cross_validate", "fit_metrics", "measure_trials", "measurement_rows", "normative_targets", "parameter_set",
]
