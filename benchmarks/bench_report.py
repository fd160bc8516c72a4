"""Benchmark of issue 22 item 1, "figures drawn by the reader's browser": the share of a study run
spent on its figures and its report, on the paper-scale study (17 subjects x 4 angles x 6 trials =
68 recordings, about 600 MB of CSV, :func:`synergysim.simulation.write_study` with seed 11, as
``bench_study_scale.py``).

One serial run in this process from an empty output folder, with a stopwatch around each step that
makes figures: per recording, the localisation figure (before: drawn with matplotlib and written as
a PNG, ``stages._localisation_png``; after: its compact data, ``figure_data.localisation_data``,
and the ``.npz`` written), the study figures (``runner._study_figures``; after: each drawn only
when looked up), the figure files written at the end (``write_figures``, only with ``[report]
figures = "png"``) and the HTML report (``write_report``). The same code path is timed whichever
version of synergysim is on ``PYTHONPATH`` (run it once with the old tree, once with the new).

Run: ``PYTHONPATH=src python benchmarks/bench_report.py --data DIR --label after [--figures png]``;
the results are merged into ``bench_report.json`` beside this script under the label.

``--writing`` (issue 22 item 3, the output writing half) times instead every step of the run that
writes its outputs: the OpenSim files of each trial (``stages.opensim_trial_files``), the unit
cache's entries (``UnitCache.put``), the files the units' keepers write or check (each recording's
figure data, the OpenSim files' check, ``pipeline._written``) and the outputs at the end
(``runner._write_outputs``: the tables, ``store.write_table``; the HTML report, ``write_report``;
the figure data, JSON documents). ``--study`` and ``--out`` name the study folder and the output
folder (default: under ``--data``); the results go under ``"writing"`` in the JSON. Run the old
and the new tree in turn (interleaved: the machine is shared, so only pairs run close together
compare).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
import sys
import time
from pathlib import Path

STUDY = {"subjects": 17, "angles": (0, 20, 60, 90), "trials": 6, "seed": 11}


def _stopwatch(module, name: str, totals: dict, key: str) -> bool:
    """Wrap ``module.name`` so its calls add their wall time to ``totals[key]``; False when the
    module has no such function (the other version of the code)."""
    function = getattr(module, name, None)
    if function is None:
        return False

    @functools.wraps(function)
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[key] = totals.get(key, 0.0) + time.perf_counter() - start
            totals[f"{key}_calls"] = totals.get(f"{key}_calls", 0) + 1

    setattr(module, name, timed)
    return True


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, required=True, help="folder holding the study (written once) and the output")
    parser.add_argument("--label", required=True, help="the results' name in the JSON (before / after)")
    parser.add_argument("--figures", default=None, help="[report] figures (after only: browser, png, svg)")
    parser.add_argument("--json", type=Path, default=Path(__file__).with_name("bench_report.json"))
    parser.add_argument("--writing", action="store_true", help="time the output writing (issue 22 item 3)")
    parser.add_argument("--study", type=Path, default=None, help="the study folder (default DATA/paper)")
    parser.add_argument("--out", type=Path, default=None, help="the output folder (default DATA/out_LABEL)")
    args = parser.parse_args()
    if args.writing:
        return writing(args)

    import synergysim
    from synergysim.study import pipeline, runner, stages

    study = args.data / "paper"
    if not study.exists():
        from synergysim.simulation import write_study

        write_study(study.with_name("paper_tmp"), subjects=STUDY["subjects"], angles=STUDY["angles"],
                    trials=STUDY["trials"], seed=STUDY["seed"])
        study.with_name("paper_tmp").rename(study)
    out = args.data / f"out_{args.label}"
    shutil.rmtree(out, ignore_errors=True)

    totals: dict = {}
    import synergysim.report as report
    import synergysim.report.figures as figures
    import synergysim.report.html as html

    if hasattr(stages, "_localisation_png"):  # before: each recording's figure drawn and written as a PNG
        # the study figures' PNGs (figure_png outside a localisation figure) are timed apart
        _stopwatch(figures, "figure_png", totals, "study_figure_pngs_s")
        _stopwatch(stages, "_localisation_png", totals, "localisation_figures_s")
        localised = stages._localisation_png

        def localisation_png(*args, **kwargs):  # its PNG is in its own time, not the study figures'
            before = totals.get("study_figure_pngs_s", 0.0)
            value = localised(*args, **kwargs)
            totals["study_figure_pngs_s"] = before  # not a study figure
            totals["study_figure_pngs_s_calls"] = totals.get("study_figure_pngs_s_calls", 1) - 1
            return value

        stages._localisation_png = localisation_png
    else:  # after: the compact data of each recording's figure (imported inside the unit) and its .npz
        import synergysim.report.figure_data as figure_data

        _stopwatch(figure_data, "localisation_data", totals, "localisation_figures_s")
        _stopwatch(pipeline, "figure_data_npz", totals, "localisation_files_s")
        _stopwatch(figures, "write_figures", totals, "figure_files_s")
    _stopwatch(runner, "_study_figures", totals, "study_figures_s")
    _stopwatch(html, "write_report", totals, "report_s")
    report.write_report = html.write_report
    _stopwatch(runner, "_write_outputs", totals, "outputs_s")

    config = {} if args.figures is None else {"report": {"figures": args.figures}}
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    result = runner.run_study(study, config, out=out, progress="none")
    wall = time.perf_counter() - start
    load_after = os.getloadavg()[0]
    # the study figures of the old code were drawn in the run and written (PNG) in _write_outputs;
    # the figures' share is every timed step but the outputs' other writes (tables, JSON)
    share_s = sum(totals.get(k, 0.0) for k in ("localisation_figures_s", "localisation_files_s", "study_figures_s",
                                               "study_figure_pngs_s", "report_s", "figure_files_s"))
    page = out / "report.html"
    entry = {
        "synergysim": synergysim.__version__ if hasattr(synergysim, "__version__") else "",
        "code": str(Path(synergysim.__file__).parent),
        "figures": args.figures or "default",
        "recordings": len(result.tables["recordings"]),
        "wall_s": round(wall, 2),
        "load_average_1min": [round(load_before, 2), round(load_after, 2)],  # the machine is shared
        "stage_seconds": result.provenance.get("stage_seconds"),
        **{k: (round(v, 3) if isinstance(v, float) else v) for k, v in sorted(totals.items())},
        "figures_and_report_s": round(share_s, 3),
        "figures_and_report_share": round(share_s / wall, 4),
        "report_mb": round(page.stat().st_size / 1e6, 2),
        "figures_folder_mb": round(sum(p.stat().st_size for p in (out / "figures").rglob("*") if p.is_file()) / 1e6, 2),
    }
    results = json.loads(args.json.read_text()) if args.json.exists() else {}
    results[args.label] = entry
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(entry, indent=2))


#: The writing steps ``--writing`` times: (module, function, key); a step the tree lacks is skipped.
WRITING_STEPS = (
    ("synergysim.study.runner", "_write_outputs", "outputs_s"),
    ("synergysim.study.runner", "write_table", "tables_s"),
    ("synergysim.report", "write_report", "report_s"),
    ("synergysim.study.stages", "opensim_trial_files", "opensim_files_s"),
    ("synergysim.study.pipeline", "figure_data_npz", "unit_figure_data_s"),
    ("synergysim.study.pipeline", "atomic_write_bytes", "unit_writes_s"),
    ("synergysim.study.pipeline", "_written", "opensim_check_s"),
)


def writing(args) -> None:
    """One serial paper-scale run with a stopwatch on each step that writes the run's outputs."""
    import importlib

    import synergysim
    from synergysim.study import runner
    from synergysim.study.store import UnitCache

    study = args.study or args.data / "paper"
    out = args.out or args.data / f"out_{args.label}"
    shutil.rmtree(out, ignore_errors=True)
    totals: dict = {}
    timed = [key for module, name, key in WRITING_STEPS if _stopwatch(importlib.import_module(module), name, totals, key)]
    _stopwatch(UnitCache, "put", totals, "cache_put_s")
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    result = runner.run_study(study, {}, out=out, progress="none")
    wall = time.perf_counter() - start
    load_after = os.getloadavg()[0]
    # the whole of the writing: the units' (OpenSim files, cache entries, figure data written or
    # checked where they run) and the outputs at the end (which hold the tables and the report); a
    # rewrite by the OpenSim check (none in a run from an empty folder) would be counted twice
    units = sum(totals.get(k, 0.0) for k in ("opensim_files_s", "cache_put_s", "unit_figure_data_s", "unit_writes_s"))
    check = totals.get("opensim_check_s", 0.0)
    entry = {
        "code": str(Path(synergysim.__file__).parent),
        "recordings": len(result.tables["recordings"]),
        "wall_s": round(wall, 2),
        "load_average_1min": [round(load_before, 2), round(load_after, 2)],
        "stage_seconds": result.provenance.get("stage_seconds"),
        **{k: (round(v, 3) if isinstance(v, float) else v) for k, v in sorted(totals.items())},
        "timed": timed,
        "writing_s": round(units + check + totals.get("outputs_s", 0.0), 3),
    }
    results = json.loads(args.json.read_text()) if args.json.exists() else {}
    results.setdefault("writing", {})[args.label] = entry
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(entry, indent=2))


if __name__ == "__main__":
    sys.exit(main())
