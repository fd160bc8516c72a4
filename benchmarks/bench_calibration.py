"""Benchmark: per-subject calibration against the dynamometer on synthetic studies with a hidden leg.

Run: ``python benchmarks/bench_calibration.py [--subjects 3] [--seed 21] [--json] [--out PATH]``.
Pins itself to one core with BLAS threads 1. Writes a synthetic study with a dynamometer
(``write_study(..., with_torque=True)``: paper-sized, 4 angles x 6 trials per subject, 5 s
contractions, 4 s rests; each subject's hidden leg in the ground truth), computes its tables as a
run does (read, localise, measure the torque, activations by the paper's method), then per subject:

- the wall time of one calibration (the fit on the fast evaluator, OpenSim's re-check of every
  trial and the calibrated ``.osim``), the issue's bar being at most 10 s on one core;
- the fit, leave-one-angle-out and leave-one-trial-out cross-validation (R², RMSE in N·m and in %
  of the subject's peak torque, bias) beside the uncalibrated model on the same trials;
- the hidden strength scales recovered, from the EMG (the study's normalised EMG, whose scale
  the calibration cannot know) and from the true activations (the EMG on its true scale);
- the parameter set the default (``parameters="auto"``) chose, each parameter's 95 % interval and
  whether it is identified.

Then the **coverage table** (``--coverage-seeds``): synthetic studies of the ordinary design
(4 angles x 5 trials, 2 subjects each, short contractions) for several seeds; each subject
calibrated by default (a) on its true activations (every hidden value known: strength, lengths,
gains 1, A 0) and (b) on the study's EMG (the hidden lengths are known there too; the strength is
relative to the EMG normalisation and has no hidden value to compare with); per kind of
parameter, how many were identified and how many of their 95 % intervals hold the hidden value,
and the leave-one-angle-out R² of (b).

The raw results are saved as JSON (default ``bench_calibration.json`` next to this script).
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from datetime import datetime, timezone  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

DEFAULT_OUT = Path(__file__).with_suffix(".json")


def _tables(folder: Path):
    from synergysim.study import stages
    from synergysim.study.config import as_config

    config = as_config(None)
    recording_config = {**stages.recording_config(config), "report": {"dpi": 40}}
    trials, activities = {}, []
    for path in stages.find_recordings(folder):
        relative = path.relative_to(folder).as_posix()
        value = stages.recording_unit(str(path), str(folder), recording_config)
        if "failure" in value:
            raise SystemExit(f"{relative}: {value['failure']}")
        trials[relative] = value["trials"]
        activities.append(value["recordings"][0]["activity"])
    activations = stages.study_activations(activities, config)
    return pd.DataFrame([row for rows in trials.values() for row in rows]), activations["table"]


def _true_scale(data, truth):
    """The subject's trials with the true activations as the EMG."""
    from synergysim.recording import CANONICAL_MUSCLES

    by_key = {(e["file"], t["index"]): t for e in truth["recordings"] for t in e["trials"]}
    acts = np.array([[by_key[(r, int(k))]["activations"][m] for m in CANONICAL_MUSCLES]
                     for r, k in zip(data.recording, data.trial)])
    copy = data.subset(np.ones(len(data), dtype=bool))
    copy.emg, copy.activations = acts, acts
    return copy


def _metrics(m):
    return {k: (round(float(m[k]), 4) if isinstance(m[k], (float, np.floating)) else m[k]) for k in
            ("r2", "rmse_nm", "rmse_pct", "bias_nm", "n")}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=3)
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--coverage-seeds", type=int, nargs="*", default=[11, 23, 37, 51, 64, 78])
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    from synergysim.calibration import calibrate, calibration_trials, cross_validate
    from synergysim.model import build_knee_model
    from synergysim.simulation import write_study

    results = {"started": datetime.now(timezone.utc).isoformat(timespec="seconds"), "python": platform.python_version(),
               "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None, "subjects": []}
    with tempfile.TemporaryDirectory(prefix="bench-calibration-") as folder:
        folder = Path(folder) / "study"
        started = time.perf_counter()
        truth = write_study(folder, subjects=args.subjects, angles=(0, 20, 60, 90), trials=6, seed=args.seed,
                            with_torque=True)
        results["study_write_s"] = round(time.perf_counter() - started, 2)
        started = time.perf_counter()
        trials, activations = _tables(folder)
        results["tables_s"] = round(time.perf_counter() - started, 2)
        model = build_knee_model()
        for subject in sorted(trials["subject"].unique()):
            hidden = truth["legs"][subject]["parameters"]
            data = calibration_trials(activations, trials, subject=subject)
            times = []
            for _ in range(3):
                started = time.perf_counter()
                calibration = calibrate(model, data, osim_path=Path(folder) / f"{subject}.osim")
                times.append(time.perf_counter() - started)
            loao_started = time.perf_counter()
            _, loao = cross_validate(model, data, "leave-one-angle-out")
            loao_s = time.perf_counter() - loao_started
            loto_started = time.perf_counter()
            _, loto = cross_validate(model, data, "leave-one-trial-out")
            loto_s = time.perf_counter() - loto_started
            true_scale = calibrate(model, _true_scale(data, truth), opensim_check=False).parameter_values()
            values = calibration.parameter_values()
            recovered = {}
            for kind, groups in hidden.items():
                for group, value in groups.items():
                    name = f"{kind}:{group}"
                    if name not in values or name not in true_scale:
                        continue  # a group the default kept generic (the trials do not load it)
                    recovered[name] = {"hidden": value, "from_emg": round(values[name], 4),
                                       "from_true_activations": round(true_scale[name], 4),
                                       "identified": next(r["identified"] for r in calibration.parameters
                                                          if r["name"] == name)}
            results["subjects"].append({
                "subject": subject, "n_trials": len(data), "peak_nm": round(data.peak_nm, 2),
                "parameter_set": calibration.parameter_set, "parameter_set_reason": calibration.parameter_set_reason,
                "parameters": {r["name"]: {"value": round(r["value"], 4),
                                           "ci95": [round(r["ci95_low"], 4), round(r["ci95_high"], 4)],
                                           "identified": r["identified"], "confounded_with": r["confounded_with"]}
                               for r in calibration.parameters},
                "calibration_s": {"median": round(float(np.median(times)), 3), "min": round(min(times), 3),
                                  "max": round(max(times), 3)},
                "nfev": calibration.optimiser["nfev"], "fit": _metrics(calibration.fit),
                "evaluator_max_difference_nm": calibration.fit["evaluator_max_difference_nm"],
                "leave_one_angle_out": {**_metrics(loao), "seconds": round(loao_s, 2)},
                "leave_one_trial_out": {**_metrics(loto), "seconds": round(loto_s, 2)},
                "uncalibrated": _metrics(loao["generic"]), "bounds_hit": calibration.bounds_hit,
                "recovered": recovered,
            })
    if args.coverage_seeds:
        results["coverage"] = coverage(args.coverage_seeds)
    results["finished"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        for s in results["subjects"]:
            print(f"{s['subject']}: calibration {s['calibration_s']['median']:.2f} s; fit R² {s['fit']['r2']:.3f}; "
                  f"LOAO R² {s['leave_one_angle_out']['r2']:.3f}, RMSE {s['leave_one_angle_out']['rmse_nm']:.1f} N·m "
                  f"({s['leave_one_angle_out']['rmse_pct']:.1f} %); LOTO R² {s['leave_one_trial_out']['r2']:.3f}; "
                  f"uncalibrated R² {s['uncalibrated']['r2']:.3f}, RMSE {s['uncalibrated']['rmse_nm']:.1f} N·m")
            for name, r in s["recovered"].items():
                print(f"   {name}: hidden {r['hidden']}, from EMG {r['from_emg']}, from true activations "
                      f"{r['from_true_activations']}{'' if r['identified'] else ' (not identified)'}")
        for source, table in results.get("coverage", {}).get("by_kind", {}).items():
            for kind, row in table.items():
                print(f"coverage ({source}) {kind}: {row['identified']} identified of {row['fitted']}, "
                      f"{row['covered']} intervals hold the hidden value")
    return results


def _hidden(truth, subject, name):
    kind, _, target = name.partition(":")
    if kind == "emg_gain":
        return 1.0
    if kind == "shape_factor":
        return 0.0
    return float(truth["legs"][subject]["parameters"].get(kind, {}).get(target, 1.0))


def coverage(seeds) -> dict:
    """The coverage table (see the module's text)."""
    from synergysim.calibration import calibrate, calibration_trials, cross_validate
    from synergysim.model import build_knee_model
    from synergysim.simulation import write_study

    model = build_knee_model()
    cases, folds, times = [], [], []
    for seed in seeds:
        with tempfile.TemporaryDirectory(prefix="bench-coverage-") as folder:
            folder = Path(folder) / "study"
            truth = write_study(folder, subjects=2, angles=(0, 30, 60, 90), trials=5, seed=seed, rest_s=2.0,
                                trial_s=1.5, with_torque=True)
            trials, activations = _tables(folder)
        for subject in sorted(trials["subject"].unique()):
            data = calibration_trials(activations, trials, subject=subject)
            for source, trial_data in (("true_activations", _true_scale(data, truth)), ("study_emg", data)):
                started = time.perf_counter()
                fitted = calibrate(model, trial_data, opensim_check=False)
                times.append(time.perf_counter() - started)
                for row in fitted.parameters:
                    if source == "study_emg" and row["kind"] not in ("optimal_fiber_length", "tendon_slack_length"):
                        continue  # relative to the EMG normalisation: no hidden value
                    hidden = _hidden(truth, subject, row["name"])
                    cases.append({"seed": seed, "subject": subject, "source": source, "name": row["name"],
                                  "kind": row["kind"], "hidden": hidden, "value": round(row["value"], 4),
                                  "ci95": [round(row["ci95_low"], 4), round(row["ci95_high"], 4)],
                                  "identified": row["identified"], "confounded_with": row["confounded_with"],
                                  "covered": bool(row["ci95_low"] <= hidden <= row["ci95_high"]),
                                  "parameter_set": fitted.parameter_set})
            _, loao = cross_validate(model, data, "leave-one-angle-out")
            folds.append({"seed": seed, "subject": subject, "r2": round(loao["r2"], 4),
                          "rmse_pct": round(loao["rmse_pct"], 2)})
    by_kind: dict = {}
    for case in cases:
        row = by_kind.setdefault(case["source"], {}).setdefault(case["kind"], {"fitted": 0, "identified": 0, "covered": 0,
                                                                               "covered_all": 0})
        row["fitted"] += 1
        row["covered_all"] += case["covered"]
        if case["identified"]:
            row["identified"] += 1
            row["covered"] += case["covered"]
    summary = {}
    for source, table in by_kind.items():
        identified = sum(r["identified"] for r in table.values())
        covered = sum(r["covered"] for r in table.values())
        summary[source] = {"identified": identified, "covered": covered,
                           "coverage": round(covered / identified, 3) if identified else None}
    return {"seeds": list(seeds), "design": "4 angles (0, 30, 60, 90 deg) x 5 trials, 2 subjects per seed",
            "by_kind": by_kind, "summary": summary, "leave_one_angle_out": folds,
            "calibration_s_median": round(float(np.median(times)), 3), "cases": cases}


if __name__ == "__main__":
    main()
