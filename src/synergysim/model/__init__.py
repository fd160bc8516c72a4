"""The musculoskeletal knee-extension model on OpenSim (the only package that imports ``opensim``).

- :func:`build_knee_model` builds the paper's supine right-leg model (gait2392 lineage: Delp et al.
  1990, Anderson & Pandy 1999/2001, Thelen 2003 muscles) from the packaged parameter table;
- :func:`load_model` takes any user ``.osim`` model, matching its muscles to the canonical names;
- :class:`KneeModel` carries the knee conventions (flexion-positive degrees, extension-positive
  N·m) and exports ``.osim`` files;
- :mod:`synergysim.model.curves` gives moment-arm and maximal-torque curves, and
  :func:`synergysim.model.picture.leg_picture` a sagittal picture of the leg.

OpenSim is imported inside functions only, so ``import synergysim`` stays fast.
"""

from __future__ import annotations

from synergysim.model.knee_model import KneeModel, build_knee_model, detect_flexion_sign, load_model
from synergysim.model.parameters import load_parameters

__all__ = ["KneeModel", "build_knee_model", "detect_flexion_sign", "load_model", "load_parameters"]
