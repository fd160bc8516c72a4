"""Benchmark of the study pipeline (issue 6): the demo's wall time and peak memory, and the time per
recording as the study grows (1, 4, 16 recordings), serially and on a 2-worker local Dask cluster.

Run: ``python benchmarks/bench_study.py [--out DIR] [--sizes 1,4,16] [--skip-demo]``. Prints a
Markdown table (paste it into benchmarks/README.md) and writes ``bench_study.json`` into DIR.
Each run starts from an empty output folder (no cache), 6 trials per recording, the default
configuration (the paper's GA: 20 generations, population 50).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: study size -> (subjects, angles) giving that many recordings
LAYOUTS = {1: (1, (60,)), 4: (1, (0, 20, 60, 90)), 16: (4, (0, 20, 60, 90))}


def _timed_subprocess(args) -> tuple[float, float, int]:
    """(wall seconds, peak RSS of the child in MB, exit code) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    completed = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - start
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if completed.returncode not in (0, 3):
        sys.stderr.write(completed.stderr)
    # ru_maxrss of children is the largest child so far; runs go from small to large
    return wall, max(peak_kb, before) / 1024.0, completed.returncode


def bench_demo(folder: Path, *, workers: int | None) -> dict:
    out = folder / f"demo-{'serial' if workers is None else f'{workers}w'}"
    args = [sys.executable, "-m", "synergysim", "demo", "--out", str(out), "--quiet"]
    if workers:
        args += ["--workers", str(workers)]
    wall, peak_mb, code = _timed_subprocess(args)
    provenance = json.loads((out / "results" / "provenance.json").read_text())
    return {"what": "demo (3 subjects x 4 angles x 6 trials, writing the study included)",
            "workers": workers or 0, "wall_s": round(wall, 1), "pipeline_s": provenance["wall_time_s"],
            "peak_rss_mb": round(peak_mb), "exit_code": code}


def bench_sizes(folder: Path, sizes, *, workers: int | None) -> list[dict]:
    from synergysim import run_study
    from synergysim.synthetic import write_study

    rows = []
    for size in sizes:
        subjects, angles = LAYOUTS[size]
        study = folder / f"study-{size}"
        if not study.exists():
            write_study(study, subjects=subjects, angles=angles, trials=6, seed=11)
        out = folder / f"out-{size}-{workers or 0}"
        start = time.perf_counter()
        result = run_study(study, None, out=out, workers=workers, progress="none")
        wall = time.perf_counter() - start
        rows.append({"recordings": size, "trials": len(result.tables["trials"]), "workers": workers or 0,
                     "wall_s": round(wall, 1), "s_per_recording": round(wall / size, 2),
                     "failures": len(result.tables["failures"])})
        print(f"  {size:>2} recordings, workers={workers or 0}: {wall:.1f} s", file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--sizes", default="1,4,16")
    parser.add_argument("--skip-demo", action="store_true")
    args = parser.parse_args(argv)
    folder = args.out or Path(tempfile.mkdtemp(prefix="synergysim-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    sizes = [int(s) for s in args.sizes.split(",")]
    results = {"cpus": os.cpu_count(), "demo": [], "sizes": []}
    if not args.skip_demo:
        for workers in (None, 2):
            results["demo"].append(bench_demo(folder, workers=workers))
            print(f"  demo workers={workers or 0}: {results['demo'][-1]}", file=sys.stderr, flush=True)
    for workers in (None, 2):
        results["sizes"].extend(bench_sizes(folder, sizes, workers=workers))
    (folder / "bench_study.json").write_text(json.dumps(results, indent=2))
    print(f"machine: {results['cpus']} CPUs\n")
    if results["demo"]:
        print("| demo | workers | wall (s) | pipeline (s) | peak RSS (MB) |\n|---|---|---|---|---|")
        for row in results["demo"]:
            print(f"| 3 x 4 x 6 | {row['workers'] or 'serial'} | {row['wall_s']} | {row['pipeline_s']} | {row['peak_rss_mb']} |")
        print()
    print("| recordings | trials | workers | wall (s) | s / recording |\n|---|---|---|---|---|")
    for row in results["sizes"]:
        print(f"| {row['recordings']} | {row['trials']} | {row['workers'] or 'serial'} | {row['wall_s']} | {row['s_per_recording']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
