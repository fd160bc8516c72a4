"""Write ``fitness_reference.json``: resting angles and a batched GA run on the OpenSim knee.

Recorded once from the code before the resting-angle search evaluated each pattern's torque
through the fast evaluator's per-pattern interpolation (main at 70aa8c3: the lazy grid walk with a
``muscle_torque`` call per chunk), so ``tests/evolve/test_fitness_reference.py`` can hold the
resting angles and the batched GA's results on the default knee model (``build_knee_model()``)
bit for bit. Floats are written by ``json`` (shortest repr, which reads back to the same double).
Re-run only when a result is meant to change: ``python tests/evolve/data/record_fitness_reference.py``.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np


def _knee_reference_module():
    """``record_knee_reference.py`` beside this file (its ``_result``: a GA result as JSON data)."""
    path = Path(__file__).with_name("record_knee_reference.py")
    spec = importlib.util.spec_from_file_location("record_knee_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_result = _knee_reference_module()._result

NATURAL = [0.8, 1.0, 0.7, 0.1, 0.15, 0.1, 0.05]
GA = {"generations": 6, "population": 20}
#: (knee flexion deg, scale of the natural pattern giving the target torque) of the batched trials
BATCHED_TRIALS = [(0.0, 0.5), (20.0, 1.0), (60.0, 0.8), (90.0, 0.6)]


def resting_cases(knee):
    """(activations (n, 7), start angles (n,), counter torques (n,)): random patterns at random
    starts and counter torques, plus the edge cases (no sign change in the direction of motion:
    the joint ends at the range's end; starts on the range's ends and on grid angles; patterns at
    rest and at full activation; no net torque at the start; several sign changes)."""
    from synergysim.evolve import StaticRestingAngle

    rng = np.random.default_rng(20261217)
    lo, hi = knee.angle_range_deg
    grid = StaticRestingAngle(knee)._grid
    n = 400
    A = rng.random((n, 7))
    A[rng.random((n, 7)) < 0.3] = 0.0  # many patterns with silent channels
    start = rng.uniform(lo, hi, n)
    counter = rng.uniform(-60.0, 120.0, n)
    A[:40] /= A[:40].max(axis=1, keepdims=True).clip(1e-12)  # max-gene patterns, as the GA's
    start[40:60] = grid[rng.integers(0, grid.size, 20)]  # starts exactly on grid angles
    start[60:70], start[70:80] = lo, hi  # starts on the range's ends
    counter[80:90] = 1e4  # a counter torque no muscle beats: the knee flexes to the end of its range
    counter[90:100] = -1e4  # ... or extends to it
    A[100:110] = 0.0  # no activation (passive muscles and gravity only)
    A[110:120] = 1.0  # every channel at 1
    A[120:130] = A[130:140] = np.array(NATURAL)
    start[120:140] = np.linspace(lo, hi, 20)  # one pattern from starts across the range
    counter[120:140] = 60.0
    return A, start, counter


def record() -> dict:
    from synergysim.evolve import StaticRestingAngle, evolve_trials_batched, make_target
    from synergysim.model import build_knee_model
    from synergysim.protocol import knee_torque_function

    knee = knee_torque_function(build_knee_model())
    resting = StaticRestingAngle(knee)
    A, start, counter = resting_cases(knee)
    out = {"resting_angles": resting.resting_angles(A, start_angle_deg=start, counter_torque_nm=counter).tolist()}
    # the scalar-start evaluator (pymoo's GA and the other searches): one start, one counter torque
    out["resting_scalar_start"] = resting(A[:200], start_angle_deg=45.0, counter_torque_nm=80.0).tolist()
    targets = [make_target(knee, angle_deg=a, natural_activations=np.array(NATURAL) * s) for a, s in BATCHED_TRIALS]
    out["batched"] = [_result(r) for r in evolve_trials_batched(knee, [t for t in targets for _ in (1, 2)],
                                                                seeds=[1, 2] * len(targets), **GA)]
    return out


if __name__ == "__main__":
    path = Path(__file__).with_name("fitness_reference.json")
    path.write_text(json.dumps(record(), indent=1) + "\n")
    print(f"wrote {path}")
