"""Benchmark of issues 13 and 22, "the study at the speed of its input": the paper-scale study (17
subjects x 4 angles x 6 trials = 68 recordings, about 600 MB of CSV) run by the CLI from an empty
output folder, against the time pandas takes to parse its files; ``--workers 2`` against the
serial run; the demo; each stage's share of a run, and the time a run spends writing its outputs.

Measured in one run of this script (one command):

1. pandas' parse of every file of the study (the floor of any run), twice;
2. the serial run and the ``--workers 2`` run, interleaved and repeated (``--repeats``, default 2;
   the order alternates), each with the load average before and after: on a shared machine the
   ratio of neighbouring runs is what can be compared, not the seconds. Their tables are compared
   exactly, and a ``--resume`` of the finished serial run must compute no unit;
3. the demo (``synergysim demo``, its study written included);
4. a ``--workers 2`` run with the CPU seconds of the client and each worker per stage, projected
   to a machine with both cores free (:func:`cpu_accounting`): on this shared machine the kernel
   shares the cores between sessions (autogroup), so a busy neighbour takes the second core's
   share from the workers and no wall-time ratio under load says what two free cores give;
5. one serial run under cProfile of this source tree and, with ``--before SRC``, of another
   (e.g. the ``src`` of main before a change), interleaved: each stage's share of the run, and the
   seconds spent writing outputs (the unit cache, the OpenSim files, the localisation figures'
   files, the tables, figure files and report; the PNG encoding of the study figures beside).

The issue's limits: the paper-scale study in at most 4x pandas' parse, ``--workers 2`` at most 0.6x
the serial time, the demo in at most 10 s on an idle machine.

Run: ``python benchmarks/bench_study_scale.py [--data DIR] [--repeats 2] [--before SRC] [--json PATH]``
(about 6 minutes on the 2-core machine when idle, 10-15 minutes under a load of 4-5; DIR, default
a new temporary folder, holds the study, written once and reused, and the outputs). Prints
Markdown for benchmarks/README.md and writes the raw results to ``bench_study_scale.json`` beside
this script.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_study import _PEAK_WRAPPER  # noqa: E402  (the peak-RSS wrapper of the study benchmark)

SOURCE = Path(__file__).resolve().parents[1] / "src"
#: the paper's study: 17 subjects x 4 angles, 6 trials per recording
SUBJECTS, ANGLES, TRIALS = 17, (0, 20, 60, 90), 6

#: Where a run writes its outputs, as (file name ending, function name) in a cProfile: each call's
#: cumulative time is writing (none of them calls another). ``keep``/``__call__``: the recording
#: and trial keepers (localisation figures' and OpenSim files; a closure before issue 22, a class
#: after); ``opensim_trial_files``: the trial's OpenSim files made and written.
WRITERS = (("store.py", "put"), ("pipeline.py", "keep"), ("pipeline.py", "__call__"),
           ("stages.py", "opensim_trial_files"), ("runner.py", "_write_outputs"))

#: Profiles one serial run (argv: study, out, profile file) in a process whose source is PYTHONPATH's.
_PROFILED_RUN = ("import cProfile, sys; from synergysim.study.runner import run_study; "
                 "cProfile.run('run_study(sys.argv[1], out=sys.argv[2], progress=\"none\")', sys.argv[3])")


def pandas_parse_seconds(study: Path) -> float:
    """Seconds pandas' C parser takes to read every CSV file of the study."""
    import pandas as pd

    start = time.perf_counter()
    for file in sorted(study.rglob("*.csv")):
        pd.read_csv(file)
    return time.perf_counter() - start


def _environment(source: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(source)}


def timed(args, *, source: Path = SOURCE) -> dict:
    """Wall seconds, CPU seconds of the command's tree (user + system), peak RSS of its largest
    process (MB), exit code, and the 1-minute load average before and after."""
    with tempfile.NamedTemporaryFile(suffix=".rss", delete=False) as handle:
        peak_file = Path(handle.name)
    load_before = os.getloadavg()[0]
    cpu_before = os.times()
    start = time.perf_counter()
    completed = subprocess.run([sys.executable, "-c", _PEAK_WRAPPER, str(peak_file), *map(str, args)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_environment(source))
    wall = time.perf_counter() - start
    cpu_after = os.times()
    peak_kb = int(peak_file.read_text() or 0)
    peak_file.unlink()
    if completed.returncode not in (0, 3):
        sys.stderr.write(completed.stderr)
    cpu = (cpu_after.children_user - cpu_before.children_user) + (cpu_after.children_system - cpu_before.children_system)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 1), "peak_rss_mb": round(peak_kb / 1024), "exit_code": completed.returncode,
            "load_before": round(load_before, 2), "load_after": round(os.getloadavg()[0], 2)}


def run(study: Path, out: Path, *extra, source: Path = SOURCE) -> dict:
    if "--resume" not in extra:
        shutil.rmtree(out, ignore_errors=True)
    row = timed([sys.executable, "-m", "synergysim", "run", study, "--out", out, "--quiet", *extra], source=source)
    provenance = json.loads((out / "provenance.json").read_text())
    row.update(pipeline_s=provenance["wall_time_s"], stage_seconds=provenance.get("stage_seconds"),
               units_computed=sum(kind["computed"] for kind in provenance.get("cache", {}).values()))
    return row


def _cpu_seconds() -> float:
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def serial_cpu_accounting(study: Path, out: Path) -> dict:
    """A serial run in this process with its CPU seconds in each parallel stage (recording, trial)
    and in all, to set beside :func:`cpu_accounting`'s."""
    from synergysim.study import executors
    from synergysim.study.runner import run_study

    stages = []
    plain_run = executors.SerialExecutor.run

    def run(self, function, calls):
        calls = list(calls)
        before, start = _cpu_seconds(), time.perf_counter()
        yield from plain_run(self, function, calls)
        stages.append({"tasks": len(calls), "wall_s": round(time.perf_counter() - start, 2),
                       "cpu_s": round(_cpu_seconds() - before, 2)})

    executors.SerialExecutor.run = run
    shutil.rmtree(out, ignore_errors=True)
    load_before, start = os.getloadavg()[0], time.perf_counter()
    try:
        result = run_study(study, out=out, progress="none")
    finally:
        executors.SerialExecutor.run = plain_run
    return {"wall_s": round(time.perf_counter() - start, 2), "load_before": round(load_before, 2),
            "load_after": round(os.getloadavg()[0], 2), "stage_seconds": result.provenance["stage_seconds"],
            "cpu_s": round(_cpu_seconds(), 2), "parallel_stages": stages}


def cpu_accounting(study: Path, out: Path) -> dict:
    """A ``--workers 2`` run in this process with the CPU seconds of the client and of each worker
    in each parallel stage (``client.run`` asks the workers at the stage's start, or when the
    cluster is up for the first stage, whose first units the client computes while it starts, and
    at its end; the cut-off's read-back is a stage of its own) and in all: what a machine with
    both cores free would take, whatever the load of this one
    (``projected_idle_s``: outside the parallel stages the larger of the client's CPU and half of
    the client's and the workers' (their imports and model builds); per stage the larger of its
    busiest worker's CPU and half of all the stage's CPU). A projection, not a measurement: it
    leaves out waiting (disk, the scheduler's round trips)."""
    from synergysim.study import executors
    from synergysim.study.runner import run_study

    stages, at_close, current = [], {}, {}
    plain_run, plain_close = executors.DaskExecutor.run, executors.DaskExecutor.close
    plain_submit = executors.DaskExecutor._submit_waiting

    def submit_waiting(self):  # the cluster is up: in a stage, its workers' CPU at the stage's start
        if current.get("workers_before") is None and current.get("open"):
            current["workers_before"] = self.client.run(_cpu_seconds)
        return plain_submit(self)

    def run(self, function, calls):
        calls = list(calls)
        client_before, start = _cpu_seconds(), time.perf_counter()
        # while the cluster starts this process computes the first units (asked once it is up)
        current.update(open=True, workers_before=None if self._still_starting() else self.client.run(_cpu_seconds))
        yield from plain_run(self, function, calls)
        current["open"] = False
        workers_before, workers_after = current["workers_before"], self.client.run(_cpu_seconds)
        stages.append({"tasks": len(calls), "wall_s": round(time.perf_counter() - start, 2),
                       "client_cpu_s": round(_cpu_seconds() - client_before, 2),
                       "workers_cpu_s": [round(workers_after[w] - workers_before[w], 2) for w in sorted(workers_after)]})

    def close(self, *, wait=True):
        if self._closing is None:
            at_close["workers_cpu_s"] = [round(v, 2) for _, v in sorted(self.client.run(_cpu_seconds).items())]
        return plain_close(self, wait=wait)

    executors.DaskExecutor._submit_waiting = submit_waiting
    executors.DaskExecutor.run, executors.DaskExecutor.close = run, close
    shutil.rmtree(out, ignore_errors=True)
    load_before, start = os.getloadavg()[0], time.perf_counter()
    try:
        result = run_study(study, out=out, workers=2, progress="none")
    finally:
        executors.DaskExecutor.run, executors.DaskExecutor.close = plain_run, plain_close
        executors.DaskExecutor._submit_waiting = plain_submit
    client = _cpu_seconds()
    client_outside = client - sum(stage["client_cpu_s"] for stage in stages)
    workers_outside = sum(at_close.get("workers_cpu_s", [])) - sum(sum(stage["workers_cpu_s"]) for stage in stages)
    projected = (max(client_outside, (client_outside + workers_outside) / 2)  # the workers' imports and model builds
                 + sum(max(max(stage["workers_cpu_s"]), (sum(stage["workers_cpu_s"]) + stage["client_cpu_s"]) / 2)
                       for stage in stages))
    return {"wall_s": round(time.perf_counter() - start, 2), "load_before": round(load_before, 2),
            "load_after": round(os.getloadavg()[0], 2), "stage_seconds": result.provenance["stage_seconds"],
            "client_cpu_s": round(client, 2), "workers_cpu_s_at_close": at_close.get("workers_cpu_s"),
            "parallel_stages": stages, "projected_idle_s": round(projected, 1)}


def same_tables(out_a: Path, out_b: Path) -> bool:
    import pandas as pd

    names = sorted(p.name for p in out_a.glob("*.parquet"))
    if names != sorted(p.name for p in out_b.glob("*.parquet")):
        return False
    for name in names:
        try:
            pd.testing.assert_frame_equal(pd.read_parquet(out_a / name), pd.read_parquet(out_b / name), check_exact=True)
        except AssertionError:
            return False
    return True


def profiled(study: Path, out: Path, source: Path) -> dict:
    """One serial run under cProfile of ``source``: its stages' shares and its output writing."""
    import pstats

    shutil.rmtree(out, ignore_errors=True)
    profile = out.with_suffix(".prof")
    row = timed([sys.executable, "-c", _PROFILED_RUN, study, out, profile], source=source)
    provenance = json.loads((out / "provenance.json").read_text())
    stats = pstats.Stats(str(profile)).stats
    total = max(ct for (_, _, _, ct, _) in stats.values())  # the run_study call
    writing, figure_png = {}, 0.0
    for (filename, _, function), (_, calls, _, cumulative, callers) in stats.items():
        for ending, name in WRITERS:
            if filename.endswith(ending) and function == name:  # two keepers of one name: summed
                entry = writing.setdefault(f"{ending[:-3]}.{name}", {"calls": 0, "s": 0.0})
                entry["calls"] += calls
                entry["s"] = round(entry["s"] + cumulative, 2)
        if filename.endswith("figures.py") and function == "figure_png":  # the study figures' PNGs
            figure_png += sum(c[3] for caller, c in callers.items() if caller[2] == "_write_outputs")
    writing_s = sum(entry["s"] for entry in writing.values())
    stages = provenance.get("stage_seconds") or {}
    return {**row, "source": str(source), "profiled_s": round(total, 1), "stage_seconds": stages,
            "stage_shares": {k: round(v / provenance["wall_time_s"], 3) for k, v in stages.items()},
            "pipeline_s": provenance["wall_time_s"], "writing": writing, "writing_s": round(writing_s, 2),
            "study_figure_png_s": round(figure_png, 2), "writing_without_figure_png_s": round(writing_s - figure_png, 2)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="folder of the study and the outputs")
    parser.add_argument("--repeats", type=int, default=2, help="serial / --workers 2 pairs, interleaved")
    parser.add_argument("--before", type=Path, default=None, help="a src folder to profile as 'before'")
    parser.add_argument("--subjects", type=int, default=SUBJECTS, help="fewer for a quick check of the script")
    parser.add_argument("--json", type=Path, default=Path(__file__).with_name("bench_study_scale.json"))
    parser.add_argument("--cpu-accounting", nargs=3, metavar=("MODE", "STUDY", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(SOURCE))
    if args.cpu_accounting:  # an instrumented run, in a process of its own (below)
        mode, study, out = args.cpu_accounting
        print(json.dumps((cpu_accounting if mode == "workers_2" else serial_cpu_accounting)(Path(study), Path(out))))
        return 0
    from synergysim.simulation import write_study

    folder = args.data or Path(tempfile.mkdtemp(prefix="synergysim-scale-"))
    folder.mkdir(parents=True, exist_ok=True)
    study = folder / f"study-{args.subjects}x{len(ANGLES)}"
    if not study.exists():
        write_study(study, subjects=args.subjects, angles=ANGLES, trials=TRIALS, seed=11)
    results = {"cpus": os.cpu_count(), "recordings": args.subjects * len(ANGLES),
               "mb": round(sum(f.stat().st_size for f in study.rglob("*.csv")) / 2**20),
               "pandas_parse_s": [round(pandas_parse_seconds(study), 2) for _ in range(2)], "pairs": []}
    serial_out, workers_out = folder / "out-serial", folder / "out-2w"
    for repeat in range(args.repeats):
        pair = {}
        for mode in (("serial", "workers_2") if repeat % 2 == 0 else ("workers_2", "serial")):
            extra = ("--workers", 2) if mode == "workers_2" else ()
            pair[mode] = run(study, workers_out if extra else serial_out, *extra)
            print(f"  {mode}: {pair[mode]['wall_s']} s (load {pair[mode]['load_before']}-{pair[mode]['load_after']})",
                  file=sys.stderr, flush=True)
        pair["ratio_workers_2_to_serial"] = round(pair["workers_2"]["wall_s"] / pair["serial"]["wall_s"], 2)
        pair["tables_identical"] = same_tables(serial_out, workers_out)
        results["pairs"].append(pair)
    results["resume"] = run(study, serial_out, "--resume")
    results["resume"]["tables_identical"] = same_tables(serial_out, workers_out)
    demo_out = folder / "demo"
    shutil.rmtree(demo_out, ignore_errors=True)
    results["demo"] = timed([sys.executable, "-m", "synergysim", "demo", "--out", demo_out, "--quiet"])
    print(f"  demo: {results['demo']['wall_s']} s", file=sys.stderr, flush=True)
    for mode in ("workers_2", "serial"):
        accounting = subprocess.run([sys.executable, __file__, "--cpu-accounting", mode, study, folder / f"out-{mode}-cpu"],
                                    capture_output=True, text=True, env=_environment(SOURCE), check=True)
        results[f"cpu_accounting_{mode}"] = json.loads(accounting.stdout.splitlines()[-1])
    results["projected_idle_ratio_workers_2_to_serial"] = round(
        results["cpu_accounting_workers_2"]["projected_idle_s"] / results["cpu_accounting_serial"]["cpu_s"], 2)
    results["profiles"] = {"after": profiled(study, folder / "profile-after", SOURCE)}
    if args.before is not None:
        results["profiles"]["before"] = profiled(study, folder / "profile-before", args.before.resolve())
    import platform
    from datetime import datetime, timezone

    parse = min(results["pandas_parse_s"])
    serial_walls = [pair["serial"]["wall_s"] for pair in results["pairs"]]
    results.update(date_utc=datetime.now(timezone.utc).isoformat(timespec="minutes"), python=platform.python_version(),
                   ratio_serial_to_pandas_parse=round(min(serial_walls) / parse, 1),
                   ratios_workers_2_to_serial=[pair["ratio_workers_2_to_serial"] for pair in results["pairs"]])
    args.json.write_text(json.dumps(results, indent=2, default=str) + "\n")

    print(f"machine: {results['cpus']} CPUs; raw results: {args.json.name}\n")
    print(f"- study: {results['recordings']} recordings, {results['mb']} MB of CSV; pandas' parse "
          f"{' / '.join(map(str, results['pandas_parse_s']))} s")
    print("\n| pair | serial wall (s) | load | `--workers 2` wall (s) | load | ratio | CPU s serial / 2 workers | tables identical |")
    print("|---|---|---|---|---|---|---|---|")
    for index, pair in enumerate(results["pairs"], start=1):
        s, w = pair["serial"], pair["workers_2"]
        print(f"| {index} | {s['wall_s']} | {s['load_before']}-{s['load_after']} | {w['wall_s']} | "
              f"{w['load_before']}-{w['load_after']} | {pair['ratio_workers_2_to_serial']}x | {s['cpu_s']} / {w['cpu_s']} | "
              f"{pair['tables_identical']} |")
    account = results["cpu_accounting_workers_2"]
    print(f"\n- CPU accounting of a `--workers 2` run (load {account['load_before']}-{account['load_after']}, wall "
          f"{account['wall_s']} s): client {account['client_cpu_s']} CPU s, workers {account['workers_cpu_s_at_close']}; "
          f"parallel stages (tasks, wall, client CPU, workers' CPU): "
          + "; ".join(f"{st['tasks']}, {st['wall_s']} s, {st['client_cpu_s']} s, {st['workers_cpu_s']}" for st in account["parallel_stages"])
          + f"; projected on 2 free cores {account['projected_idle_s']} s = "
          f"{results['projected_idle_ratio_workers_2_to_serial']}x the serial run's CPU seconds")
    serial = results["cpu_accounting_serial"]
    print(f"- the serial run beside it (load {serial['load_before']}-{serial['load_after']}, wall {serial['wall_s']} s): "
          f"{serial['cpu_s']} CPU s; parallel stages (tasks, wall, CPU): "
          + "; ".join(f"{st['tasks']}, {st['wall_s']} s, {st['cpu_s']} s" for st in serial["parallel_stages"]))
    print(f"- serial / pandas' parse: {results['ratio_serial_to_pandas_parse']}x (fastest serial run)")
    print(f"- `--resume` of the finished run: {results['resume']['wall_s']} s, {results['resume']['units_computed']} units computed")
    print(f"- demo: {results['demo']['wall_s']} s (load {results['demo']['load_before']}-{results['demo']['load_after']})")
    print("\n| profiled serial run | wall (s) | load | " + " | ".join(results["profiles"]["after"]["stage_seconds"])
          + " | writing outputs (s) | of which study-figure PNGs | writing without them |")
    print("|---|---|---|" + "---|" * len(results["profiles"]["after"]["stage_seconds"]) + "---|---|---|")
    for name, p in results["profiles"].items():
        shares = " | ".join(f"{100 * p['stage_shares'].get(stage, 0):.0f} %" for stage in results["profiles"]["after"]["stage_seconds"])
        print(f"| {name} | {p['wall_s']} | {p['load_before']}-{p['load_after']} | {shares} | {p['writing_s']} | "
              f"{p['study_figure_png_s']} | {p['writing_without_figure_png_s']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
