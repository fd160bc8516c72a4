"""Benchmark of issue 22 items 2 and 3 (activity location): the GA's resting-angle search and the
activity location, before and after, measured in one run on one machine.

*Before* is the code of a baseline commit (``--baseline``, default 70aa8c3: main before issue 22)
extracted with ``git archive`` into a temporary folder; *after* is this checkout. Every
measurement runs in a fresh subprocess with that code first on ``PYTHONPATH``, before and after
alternating, ``--rounds`` times (the machine is shared: ratios come from interleaved runs, and
each figure is the best of ``--repeats`` passes in the process, in CPU time of the process, so
other programs' load counts less; the wall times are in the JSON too). Both versions' answers
are hashed and must be equal.

Workloads
---------
- **resting-angle search**: the ``StaticRestingAngle.resting_angles`` calls of the batched GA on
  4 recordings x 6 trials of the OpenSim knee (20 generations x 50 patterns: 80 calls of 300
  patterns, recorded once from a GA run); *after* also with numpy's operations
  (``compiled=False``: the reference the compiled loops of ``synergysim.protocol._kernels`` are
  held to, issue 22's third step) and, in numpy, with the whole grid in one evaluation
  (``walk_chunks = ()``) instead of the walk one, two, four, ... angles ahead;
- **batched GA**: ``evolve_trials_batched`` on the same 4 recordings (what a study's trial stage
  runs per recording);
- **activity location**: ``locate_recording_activity`` on the recordings of the demo study
  (``synergysim demo --generate-only``: 7 channels at 1976 Hz, 57 s, the paper-scale study's
  recordings), in a process that has imported what a study's process imports (threadpoolctl
  scans the loaded libraries).

With ``--tasks resting,ga`` only those workloads run (the GA's own step against main:
``--baseline d77431b --tasks resting,ga --json benchmarks/bench_fitness_ga.json``; the compiled
loops against main before them: ``--baseline 6806472 --tasks resting,ga --json
benchmarks/bench_fitness_compiled.json``); the GA
workload then also reports its time per recording (trial group) and, from one more process of
*after*, where that time goes (each function's inclusive time in the GA, through wrappers that
time every call: ``shares``).

Run: ``python benchmarks/bench_fitness.py [--rounds 3] [--repeats 5] [--baseline REV] [--tasks LIST] [--json PATH]``.
Prints Markdown for benchmarks/README.md and writes ``bench_fitness.json`` beside this script.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
NATURAL = (0.8, 1.0, 0.7, 0.1, 0.15, 0.1, 0.05)  # RF VL VM ST BF MG TA
ANGLES = (0.0, 20.0, 60.0, 90.0)
SCALES = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)  # the six trials' efforts (target torque = natural pattern x scale)


# ----------------------------------------------------------------------------- the workers


def _targets(knee):
    import numpy as np

    from synergysim.evolve import make_target

    rng = np.random.default_rng(0)
    groups = []
    for angle in ANGLES:
        natural = np.clip(np.array(NATURAL) + rng.normal(0, 0.05, 7), 0, 1)
        groups.append([make_target(knee, angle_deg=angle, natural_activations=natural * s) for s in SCALES])
    return groups


def _knee():
    from synergysim.model import build_knee_model
    from synergysim.protocol import knee_torque_function

    return knee_torque_function(build_knee_model())


def _best(run, repeats):
    cpu, wall = [], []
    for _ in range(repeats):
        c, w = time.process_time(), time.perf_counter()
        run()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return {"cpu_s": min(cpu), "wall_s": min(wall)}


def worker_capture(data: Path):
    """Record the resting_angles calls of a batched GA run (the search's inputs) into data/calls.npz."""
    import numpy as np

    from synergysim.evolve import StaticRestingAngle
    from synergysim.evolve.batched import evolve_trials_batched

    knee = _knee()
    calls = []

    class Recording(StaticRestingAngle):
        def resting_angles(self, activations, *, start_angle_deg, counter_torque_nm):
            calls.append((np.array(activations), np.array(start_angle_deg), np.array(counter_torque_nm)))
            return super().resting_angles(activations, start_angle_deg=start_angle_deg, counter_torque_nm=counter_torque_nm)

    for group in _targets(knee):
        evolve_trials_batched(knee, group, seeds=list(range(1, len(group) + 1)), evaluator=Recording(knee))
    np.savez(data / "calls.npz", **{f"{key}{i:03d}": value for i, call in enumerate(calls)
                                    for key, value in zip("asc", call)})
    return {"calls": len(calls), "patterns": int(sum(len(c[0]) for c in calls))}


def worker_resting(data: Path, repeats: int, whole_grid: bool = False, numpy_only: bool = False):
    import numpy as np

    from synergysim.evolve import StaticRestingAngle

    knee = _knee()
    stored = np.load(data / "calls.npz")
    calls = [(stored[f"a{i:03d}"], stored[f"s{i:03d}"], stored[f"c{i:03d}"]) for i in range(len(stored.files) // 3)]
    # numpy_only: the numpy operations the compiled loops are held to (compiled=False, issue 22's third step)
    search = StaticRestingAngle(knee, compiled=False) if numpy_only or whole_grid else StaticRestingAngle(knee)
    if whole_grid:
        search.walk_chunks = ()
    digest = hashlib.sha1()
    for a, s, c in calls:
        digest.update(search.resting_angles(a, start_angle_deg=s, counter_torque_nm=c).tobytes())

    def run():
        for a, s, c in calls:
            search.resting_angles(a, start_angle_deg=s, counter_torque_nm=c)

    return {**_best(run, repeats), "hash": digest.hexdigest()[:12], "calls": len(calls)}


def worker_ga(data: Path, repeats: int):
    import numpy as np

    from synergysim.evolve.batched import evolve_trials_batched

    knee = _knee()
    groups = _targets(knee)
    digest = hashlib.sha1()
    for group in groups:
        for r in evolve_trials_batched(knee, group, seeds=list(range(1, len(group) + 1))):
            digest.update(np.asarray(r.activations).tobytes() + np.float64(r.resting_angle_deg).tobytes())

    def run():
        for group in groups:
            evolve_trials_batched(knee, group, seeds=list(range(1, len(group) + 1)))

    return {**_best(run, repeats), "hash": digest.hexdigest()[:12], "recordings": len(groups)}


def worker_locate(data: Path, repeats: int):
    import numpy as np

    # what a study's process holds when it localises (threadpoolctl scans the loaded libraries)
    import matplotlib  # noqa: F401
    import opensim  # noqa: F401
    import pandas  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    import sklearn.cluster  # noqa: F401
    import sklearn.decomposition  # noqa: F401

    import synergysim.study.runner  # noqa: F401
    from synergysim.emg.trials import locate_recording_activity
    from synergysim.io import read

    recordings = [read(f) for f in sorted((data / "demo" / "study").rglob("*.csv"))]
    digest = hashlib.sha1()
    for found in [locate_recording_activity(r) for r in recordings]:
        digest.update(np.asarray(found.spectrogram).tobytes() + np.asarray(found.curve).tobytes())
        digest.update(repr(([t.as_dict() for t in found.trials], found.threshold, found.snr_db, found.notes)).encode())

    def run():
        for r in recordings:
            locate_recording_activity(r)

    result = _best(run, repeats)
    return {**result, "per_recording_ms": 1000 * result["cpu_s"] / len(recordings), "hash": digest.hexdigest()[:12],
            "recordings": len(recordings)}


def worker_shares(data: Path, repeats: int):
    """Where the batched GA's time goes: inclusive CPU time of its parts (best of ``repeats``
    runs of the 4 recordings), through wrappers timing every call (their own cost is in the total)."""
    import numpy as np  # noqa: F401

    from synergysim.evolve import batched
    from synergysim.evolve.objective import StaticRestingAngle
    from synergysim.protocol.fast import PatternTorques

    knee = _knee()
    groups = _targets(knee)
    spent: dict[str, float] = {}

    def timed(owner, name, label):
        inner = getattr(owner, name)

        def call(*args, **kwargs):
            started = time.process_time()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.process_time() - started
        setattr(owner, name, call)

    parts = [(batched._Batch, "evaluate", "evaluation (resting angles, torque, loss)"),
             (StaticRestingAngle, "_certified_steps", "  bounds: grid angles passed without evaluating"),
             (PatternTorques, "grid_torque", "  walk: torques on the grid"),
             (StaticRestingAngle, "_refine", "  refinement (Illinois) in the brackets"),
             (PatternTorques, "muscle_torque", "    its torques"),
             (PatternTorques, "walk", "  compiled walk along the grid"),
             (PatternTorques, "refine", "  compiled refinement (Illinois) in the brackets"),
             (batched, "_offspring", "offspring (tournament, SBX, PM, repair, duplicates)"),
             (batched, "_fresh", "  duplicates")]
    for owner, name, label in parts:
        timed(owner, name, label)
    best: dict[str, float] = {}
    for _ in range(repeats):
        spent.clear()
        started = time.process_time()
        for group in groups:
            batched.evolve_trials_batched(knee, group, seeds=list(range(1, len(group) + 1)))
        spent["total"] = time.process_time() - started
        for label, value in spent.items():
            best[label] = min(best.get(label, float("inf")), value)
    order = ["total"] + [label for _, _, label in parts]
    return {label: {"ms_per_recording": 1000 * best[label] / len(groups), "share": best[label] / best["total"]}
            for label in order if label in best}


WORKERS = {"capture": worker_capture, "resting": worker_resting, "resting_whole_grid": None, "resting_numpy": None,
           "ga": worker_ga,
           "locate": worker_locate, "shares": worker_shares}


# ----------------------------------------------------------------------------- the driver


def _subprocess(src: Path, task: str, data: Path, repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, __file__, "--worker", task, "--data", str(data), "--repeats", str(repeats)],
                         env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _baseline_tree(rev: str, into: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "src"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src"


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", default="70aa8c3")
    parser.add_argument("--json", type=Path, default=HERE / "bench_fitness.json")
    parser.add_argument("--tasks", default="resting,ga,locate", help="comma-separated subset of resting, ga, locate")
    parser.add_argument("--worker")
    parser.add_argument("--data", type=Path)
    args = parser.parse_args(argv)
    if args.worker:
        if args.worker == "capture":
            result = worker_capture(args.data)
        elif args.worker == "resting_whole_grid":
            result = worker_resting(args.data, args.repeats, whole_grid=True)
        elif args.worker == "resting_numpy":
            result = worker_resting(args.data, args.repeats, numpy_only=True)
        else:
            result = WORKERS[args.worker](args.data, args.repeats)
        print(json.dumps(result))
        return result

    tasks = [t for t in ("resting", "ga", "locate") if t in args.tasks.split(",")]
    if not tasks or set(args.tasks.split(",")) - set(tasks):
        parser.error(f"--tasks: expected a comma-separated subset of resting, ga, locate, got {args.tasks!r}")
    new_src = REPO / "src"
    with tempfile.TemporaryDirectory(prefix="bench_fitness_") as tmp:
        tmp = Path(tmp)
        old_src = _baseline_tree(args.baseline, tmp)
        data = tmp / "data"
        data.mkdir()
        if "locate" in tasks:
            subprocess.run([sys.executable, "-m", "synergysim", "demo", "--out", str(data / "demo"), "--generate-only", "-q"],
                           env={**os.environ, "PYTHONPATH": str(new_src)}, check=True, capture_output=True)
        captured = _subprocess(new_src, "capture", data, 1)
        rounds = []
        for _ in range(args.rounds):  # before and after alternating
            row = {}
            for task in tasks:
                row[f"{task}_before"] = _subprocess(old_src, task, data, args.repeats)
                row[f"{task}_after"] = _subprocess(new_src, task, data, args.repeats)
            if "resting" in tasks:
                row["resting_whole_grid_after"] = _subprocess(new_src, "resting_whole_grid", data, args.repeats)
                row["resting_numpy_after"] = _subprocess(new_src, "resting_numpy", data, args.repeats)
            rounds.append(row)
            print(json.dumps({k: round(v["cpu_s"], 3) for k, v in row.items()}), file=sys.stderr)
        shares = _subprocess(new_src, "shares", data, args.repeats) if "ga" in tasks else None

    def median(key, field="cpu_s"):
        return statistics.median(r[key][field] for r in rounds)

    summary = {}
    for task in tasks:
        same = all(r[f"{task}_before"]["hash"] == r[f"{task}_after"]["hash"] for r in rounds)
        ratios = [r[f"{task}_after"]["cpu_s"] / r[f"{task}_before"]["cpu_s"] for r in rounds]
        summary[task] = {"before_cpu_s": median(f"{task}_before"), "after_cpu_s": median(f"{task}_after"),
                         "before_wall_s": median(f"{task}_before", "wall_s"), "after_wall_s": median(f"{task}_after", "wall_s"),
                         "ratio_after_before": statistics.median(ratios), "ratios": ratios, "identical_results": same}
    if "resting" in tasks:
        summary["resting"]["whole_grid_cpu_s"] = median("resting_whole_grid_after")
        summary["resting"]["whole_grid_identical"] = all(r["resting_whole_grid_after"]["hash"] == r["resting_after"]["hash"]
                                                         for r in rounds)
        summary["resting"]["numpy_cpu_s"] = median("resting_numpy_after")
        summary["resting"]["numpy_identical"] = all(r["resting_numpy_after"]["hash"] == r["resting_after"]["hash"]
                                                    for r in rounds)
        summary["resting"]["ratio_compiled_numpy"] = statistics.median(
            r["resting_after"]["cpu_s"] / r["resting_numpy_after"]["cpu_s"] for r in rounds)
    if "ga" in tasks:
        n_groups = rounds[0]["ga_after"]["recordings"]
        summary["ga"]["before_ms_per_recording"] = 1000 * summary["ga"]["before_cpu_s"] / n_groups
        summary["ga"]["after_ms_per_recording"] = 1000 * summary["ga"]["after_cpu_s"] / n_groups
        summary["ga"]["shares_after"] = shares
    if "locate" in tasks:
        summary["locate"]["before_per_recording_ms"] = median("locate_before", "per_recording_ms")
        summary["locate"]["after_per_recording_ms"] = median("locate_after", "per_recording_ms")
    result = {"baseline": args.baseline, "tasks": tasks, "rounds": args.rounds, "repeats": args.repeats, "captured": captured,
              "python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
              "load_average": os.getloadavg(), "summary": summary, "per_round": rounds}
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    s = summary
    labels = {"resting": f"resting-angle search ({captured['calls']} calls, {captured['patterns']} patterns)",
              "ga": "batched GA, 4 recordings x 6 trials",
              "locate": "activity location" + (f", {rounds[0]['locate_after']['recordings']} recordings" if "locate" in tasks else "")}
    print("| workload | before (CPU s) | after (CPU s) | after / before | same results |\n|---|---|---|---|---|")
    for task in tasks:
        print(f"| {labels[task]} | {s[task]['before_cpu_s']:.3f} | {s[task]['after_cpu_s']:.3f} | "
              f"{s[task]['ratio_after_before']:.2f} | {s[task]['identical_results']} |")
    if "resting" in tasks:
        print(f"\nnumpy's operations (compiled=False): {s['resting']['numpy_cpu_s']:.3f} CPU s, compiled / numpy "
              f"{s['resting']['ratio_compiled_numpy']:.2f} (same angles: {s['resting']['numpy_identical']}); "
              f"the whole grid in one numpy evaluation: {s['resting']['whole_grid_cpu_s']:.3f} CPU s "
              f"(same angles: {s['resting']['whole_grid_identical']})")
    if "ga" in tasks:
        print(f"\nGA per recording: {s['ga']['before_ms_per_recording']:.1f} -> {s['ga']['after_ms_per_recording']:.1f} ms CPU")
        for label, value in shares.items():
            print(f"  {label:55s} {value['ms_per_recording']:6.1f} ms  {100 * value['share']:5.1f} %")
    return result


if __name__ == "__main__":
    main()
