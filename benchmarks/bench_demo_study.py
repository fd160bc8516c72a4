"""Benchmark of the demo's synthetic study (issue 22 item 5, "the demo <= 10 s idle"): ``write_study``
before and after, split into simulating the recordings and writing their Leeds CSV files, and
the whole ``synergysim demo``.

Run: ``python benchmarks/bench_demo_study.py [--before-src DIR] [--rounds R] [--demo-rounds D]
[--json PATH]``.

Each measurement runs in a fresh Python process (imports excluded from the ``write_study``
figures, included in the demo's wall time), the variants interleaved round by round, the
machine's load average noted before each (it is shared: the minimum over the rounds is the cost,
the rest is other people's load; the CPU seconds of the measured process, less sensitive to it,
are noted beside). The variants of ``write_study`` (the demo's study: 3 subjects,
angles 0, 20, 60 and 90 degrees, 6 trials, seed 0):

- ``before``: the package at ``--before-src`` (e.g. ``/work/main/src`` before this work), as is;
- ``percent``: this tree with the writer as it was before, one ``row % tuple(values)`` per sample
  (:func:`_write_percent`, a copy of the earlier ``format_leeds_csv``);
- ``after``: this tree as is.

Every variant's study must have the same bytes (sha256 of every file; the run fails otherwise).
``--demo-rounds`` > 0 also times ``synergysim demo --out TMP`` for ``before`` and ``after``
(wall seconds, the study's digest compared too). Prints a Markdown table (paste it into
benchmarks/README.md) and writes the raw results to ``benchmarks/bench_demo_study.json`` or PATH.
"""

from __future__ import annotations

import argparse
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
SOURCE = HERE.parent / "src"
DEMO_STUDY = dict(subjects=3, angles=(0, 20, 60, 90), trials=6, seed=0)

# Runs in the measured process: times write_study's two parts by wrapping the names the study module calls.
WORKER = r"""
import hashlib, json, sys, tempfile, time
from pathlib import Path

variant, options = sys.argv[1], json.loads(sys.argv[2])
import numpy as np
import synergysim.simulation.study as study
from synergysim.io.leeds_csv import write_leeds_csv

spent = {"simulate": 0.0, "write": 0.0, "simulate_cpu": 0.0, "write_cpu": 0.0}

def timed(name, function):
    def wrapper(*args, **kwargs):
        start, cpu = time.perf_counter(), time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            spent[name] += time.perf_counter() - start
            spent[name + "_cpu"] += time.process_time() - cpu
    return wrapper

writer = write_leeds_csv
if variant == "percent":
    sys.path.insert(0, sys.argv[3])
    from bench_demo_study import _write_percent as writer
study.simulate_recording = timed("simulate", study.simulate_recording)
study.write_leeds_csv = timed("write", writer)
out = Path(tempfile.mkdtemp(prefix="bench_demo_study_"))
start, cpu = time.perf_counter(), time.process_time()
study.write_study(out, **options)
total, total_cpu = time.perf_counter() - start, time.process_time() - cpu
digest = hashlib.sha256()
for path in sorted(p for p in out.rglob("*") if p.is_file()):
    digest.update(path.relative_to(out).as_posix().encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    path.unlink()
print(json.dumps({"write_study_s": total, "simulate_s": spent["simulate"], "write_s": spent["write"],
                  "write_study_cpu_s": total_cpu, "simulate_cpu_s": spent["simulate_cpu"],
                  "write_cpu_s": spent["write_cpu"],
                  "digest": digest.hexdigest()}))
"""


def _write_percent(path, recording) -> None:
    """``write_leeds_csv`` with the writer before issue 22: one ``row % tuple(values)`` per sample (verbatim
    ``format_leeds_csv``; the checks of ``write_leeds_csv`` are the same and left out)."""
    import numpy as np

    from synergysim._atomic import atomic_open
    from synergysim.io.leeds_csv import AUX_DECIMALS, EMG_DECIMALS, LAYOUT_COLUMNS, TIME_DECIMALS, TIME_DECIMALS_INEXACT

    with atomic_open(path, "w", encoding="utf-8", newline="\n") as stream:
        period_us = 1e6 / recording.rate_hz
        exact = abs(period_us - round(period_us)) < 1e-9
        times = np.arange(recording.n_samples) * (round(period_us) * 1e-6) if exact else recording.times()
        extra = [(label, recording.aux[name].data) for label, name in LAYOUT_COLUMNS if name in recording.aux]
        stream.write(",".join(f'"{name}"' for name in ("Times", *recording.muscles, *(e[0] for e in extra))) + "\n")
        row = (f"%.{TIME_DECIMALS}f" if exact else f"%.{TIME_DECIMALS_INEXACT}f") \
            + f",%.{EMG_DECIMALS}f" * recording.emg.shape[0] + f",%.{AUX_DECIMALS}f" * len(extra)
        table = np.column_stack([times, recording.emg.T, *(e[1] for e in extra)]).tolist()
        chunk = 20000
        for first in range(0, len(table), chunk):
            stream.write("\n".join(row % tuple(values) for values in table[first:first + chunk]))
            stream.write("\n")


def _load() -> float:
    return os.getloadavg()[0]


def _write_study(source: Path, variant: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(source)}
    done = subprocess.run([sys.executable, "-c", WORKER, variant, json.dumps(DEMO_STUDY), str(HERE)], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _demo(source: Path) -> dict:
    import hashlib
    import resource

    env = {**os.environ, "PYTHONPATH": str(source)}
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as folder:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "synergysim", "demo", "--out", folder], env=env,
                              capture_output=True, text=True)
        if done.returncode:
            raise SystemExit(f"the demo of {source} failed: {done.stderr.strip()[-2000:]}")
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        digest = hashlib.sha256()
        study = Path(folder) / "study"
        for path in sorted(p for p in study.rglob("*") if p.is_file()):
            digest.update(path.relative_to(study).as_posix().encode() + b"\0"
                          + hashlib.sha256(path.read_bytes()).digest())
    return {"wall_s": wall, "cpu_s": cpu, "digest": digest.hexdigest()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-src", type=Path, help="the package before (a src folder); omitted: no 'before'")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--demo-rounds", type=int, default=2)
    parser.add_argument("--json", type=Path, default=HERE / "bench_demo_study.json")
    args = parser.parse_args(argv)
    variants = ([("before", args.before_src.resolve(), "as-is")] if args.before_src else []) \
        + [("percent", SOURCE, "percent"), ("after", SOURCE, "as-is")]
    runs: dict[str, list[dict]] = {name: [] for name, _, _ in variants}
    for round_ in range(args.rounds):
        for name, source, variant in (variants if round_ % 2 == 0 else variants[::-1]):
            load = _load()
            result = _write_study(source, variant)
            runs[name].append({**result, "load_before": load})
            print(f"round {round_ + 1} {name:8s} write_study {result['write_study_s']:.2f} s (simulate "
                  f"{result['simulate_s']:.2f}, write {result['write_s']:.2f}; CPU {result['write_study_cpu_s']:.2f}), "
                  f"load {load:.2f}", file=sys.stderr)
    digests = {run["digest"] for results in runs.values() for run in results}
    if len(digests) != 1:
        raise SystemExit(f"the variants wrote different studies: {digests}")
    demos: dict[str, list[dict]] = {}
    demo_variants = [(name, source) for name, source, variant in variants if variant == "as-is"]
    for round_ in range(args.demo_rounds):
        for name, source in (demo_variants if round_ % 2 == 0 else demo_variants[::-1]):
            load = _load()
            result = _demo(source)
            demos.setdefault(name, []).append({**result, "load_before": load})
            print(f"round {round_ + 1} {name:8s} demo {result['wall_s']:.2f} s (CPU {result['cpu_s']:.2f}), "
                  f"load {load:.2f}", file=sys.stderr)
    if len({run["digest"] for results in demos.values() for run in results}) > 1:
        raise SystemExit("the demos wrote different studies")

    def best(results, key):
        return min(run[key] for run in results)

    summary = {name: {key: best(results, key) for key in ("write_study_s", "simulate_s", "write_s", "write_study_cpu_s",
                                                          "simulate_cpu_s", "write_cpu_s")}
               for name, results in runs.items()}
    for name, results in demos.items():
        summary[name]["demo_wall_s"] = best(results, "wall_s")
        summary[name]["demo_cpu_s"] = best(results, "cpu_s")
        summary[name]["demo_wall_median_s"] = statistics.median(run["wall_s"] for run in results)
    loads = [run["load_before"] for results in (*runs.values(), *demos.values()) for run in results]
    record = {
        "machine": {"python": platform.python_version(), "executable": sys.executable, "platform": platform.platform(),
                    "cpus": os.cpu_count()},
        "study": DEMO_STUDY, "before_src": str(args.before_src) if args.before_src else None,
        "load_range": [min(loads), max(loads)], "summary": summary, "runs": runs, "demos": demos,
        "same_bytes": True,
    }
    args.json.write_text(json.dumps(record, indent=1) + "\n")
    print("| variant | write_study s (CPU s) | simulate s (CPU s) | write s (CPU s) | demo wall s (CPU s) |")
    print("|---|---|---|---|---|")
    for name, row in summary.items():
        demo = f"{row['demo_wall_s']:.2f} ({row['demo_cpu_s']:.2f})" if "demo_wall_s" in row else "-"
        print(f"| {name} | {row['write_study_s']:.2f} ({row['write_study_cpu_s']:.2f}) | {row['simulate_s']:.2f} "
              f"({row['simulate_cpu_s']:.2f}) | {row['write_s']:.2f} ({row['write_cpu_s']:.2f}) | {demo} |")
    print(f"\nload average {min(loads):.2f}-{max(loads):.2f}; all variants wrote the same bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
