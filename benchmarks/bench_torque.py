"""Benchmark: knee torque evaluations on one core (OpenSim static, fast evaluator, counter torque).

Run: ``python benchmarks/bench_torque.py [--repeats 5] [--json] [--out PATH]``. Pins itself to one
core with BLAS threads 1. Prints evaluations per second of the static method through OpenSim
(``isometric_knee_torque``: equilibrateMuscles + moment arms), of the fast ``TorqueSurface``
(single calls, and batches of 1000 patterns), the time of one counter-torque protocol evaluation
(bisection and ramp) and of one 1-s ``release_knee`` simulation, with two ratios: each fast path
against the OpenSim static path (the baseline of the fast evaluator), and every rate against the
paper's "couple of seconds" of simulation per evaluation (0.5 evaluations per second). The raw
results are saved as JSON (default ``bench_torque.json`` next to this script).
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

#: The paper's simulator waited "a couple of seconds" of simulation per evaluation: 2 s.
PAPER_SECONDS_PER_EVALUATION = 2.0
DEFAULT_OUT = Path(__file__).with_suffix(".json")


def _rate(function, n, repeats):
    """Median calls per second of ``function`` over ``repeats`` runs of ``n`` calls."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            function()
        rates.append(n / (time.perf_counter() - start))
    return statistics.median(rates), min(rates), max(rates)


def _seconds(function, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), max(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="Where to save the raw results (JSON).")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    from synergysim.model import build_knee_model
    from synergysim.protocol import TorqueSurface, counter_torque_protocol, isometric_knee_torque, release_knee
    from synergysim.recording import CANONICAL_MUSCLES

    start = time.perf_counter()
    model = build_knee_model()
    build_s = time.perf_counter() - start
    start = time.perf_counter()
    surface = TorqueSurface(model)
    surface_s = time.perf_counter() - start
    rng = np.random.default_rng(0)
    patterns = rng.uniform(0, 1, (1000, 7))
    pattern = {m: float(v) for m, v in zip(CANONICAL_MUSCLES, (1.0, 0.8, 0.9, 0.1, 0.1, 0.0, 0.0))}
    i = iter(range(10**9))

    results = {"model_build_s": build_s, "surface_build_s": surface_s}
    results["opensim_static_per_s"] = _rate(
        lambda: isometric_knee_torque(model, 60.0, dict(zip(CANONICAL_MUSCLES, patterns[next(i) % 1000])),
                                      include_gravity=False), 300, args.repeats)
    results["fast_table_single_per_s"] = _rate(lambda: surface.muscle_torque(60.0, patterns[next(i) % 1000]), 3000, args.repeats)
    exact_single = _rate(lambda: surface.evaluate(60.0, patterns[next(i) % 1000]), 300, args.repeats)
    results["fast_exact_single_per_s"] = exact_single
    batch = _rate(lambda: surface.muscle_torque(60.0, patterns), 30, args.repeats)
    results["fast_table_batch1000_per_s"] = tuple(1000 * v for v in batch)
    batch_exact = _rate(lambda: surface.evaluate(60.0, patterns), 5, args.repeats)
    results["fast_exact_batch1000_per_s"] = tuple(1000 * v for v in batch_exact)
    results["counter_torque_bisection_s"] = _seconds(lambda: counter_torque_protocol(model, 60.0, pattern), args.repeats)
    results["counter_torque_ramp_s"] = _seconds(lambda: counter_torque_protocol(model, 60.0, pattern, search="ramp"), args.repeats)
    results["release_knee_1s_s"] = _seconds(lambda: release_knee(model, 60.0, pattern, 100.0, duration_s=1.0), args.repeats)
    check = counter_torque_protocol(model, 60.0, pattern)
    static = isometric_knee_torque(model, 60.0, pattern)
    results["counter_vs_static_rel"] = (check.muscle_torque_nm - static.knee_torque_nm) / static.knee_torque_nm
    results["counter_simulations"] = check.n_simulations
    opensim_rate = results["opensim_static_per_s"][0]
    results["ratio_to_opensim_static"] = {
        key: results[key][0] / opensim_rate
        for key in ("fast_table_single_per_s", "fast_exact_single_per_s", "fast_table_batch1000_per_s",
                    "fast_exact_batch1000_per_s")
    }
    paper_rate = 1.0 / PAPER_SECONDS_PER_EVALUATION
    results["ratio_to_paper_rate"] = {
        **{key: results[key][0] / paper_rate for key in ("opensim_static_per_s", *results["ratio_to_opensim_static"])},
        **{key: PAPER_SECONDS_PER_EVALUATION / results[key][0]
           for key in ("counter_torque_bisection_s", "counter_torque_ramp_s")},
    }
    import opensim

    results["machine"] = {"python": platform.python_version(), "opensim": opensim.GetVersion(),
                          "cpus": os.cpu_count(), "repeats": args.repeats,
                          "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps(results, indent=2))
        return
    for key, value in results.items():
        if isinstance(value, dict):
            for name, number in value.items():
                shown = f"{number:.4g}" if isinstance(number, float) else str(number)
                print(f"{key + ': ' + name:60s} {shown}")
        elif isinstance(value, tuple):
            print(f"{key:32s} median {value[0]:12.4g}  (min {value[1]:.4g}, max {value[2]:.4g})")
        else:
            print(f"{key:32s} {value:.4g}")


if __name__ == "__main__":
    main()
