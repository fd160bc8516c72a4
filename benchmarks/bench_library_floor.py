"""Benchmark of issue 22 item 5's floor: the seconds a serial paper-scale run spends inside the
library calls it must make (pandas' parse, scipy's and numpy's FFTs, scikit-learn's K-means and
NMF, OpenSim's static torque of the natural patterns, the imports of these libraries and numba's),
against pandas' parse of the study's files alone.

Each call is timed by a wrapper (wall seconds, inclusive) in one serial run in this process; the
imports are timed before the run, in a process that has imported nothing else of them. What the
libraries take is a floor no change to synergysim's own code can go below (short of replacing
the library calls, each then held to the library's answer by a test).

Run: ``python benchmarks/bench_library_floor.py [--data DIR] [--json PATH]`` (about a minute; DIR
as ``bench_study_scale.py``'s, whose paper-scale study ``DIR/study-17x4`` is written once and
reused). Prints Markdown for benchmarks/README.md and writes ``bench_library_floor.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_study_scale import ANGLES, SUBJECTS, TRIALS, pandas_parse_seconds  # noqa: E402


def _timed(owner, name: str, label: str, spent: dict) -> None:
    """Replace ``owner.name`` by a wrapper adding its calls' wall seconds to ``spent[label]``."""
    inner = getattr(owner, name)

    def call(*args, **kwargs):
        started = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[label] = spent.get(label, 0.0) + time.perf_counter() - started

    setattr(owner, name, call)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="folder of the study (bench_study_scale's --data)")
    parser.add_argument("--json", type=Path, default=Path(__file__).with_name("bench_library_floor.json"))
    args = parser.parse_args(argv)

    started = time.perf_counter()
    import numpy.fft
    import pandas
    import scipy.fft
    import scipy.signal  # noqa: F401  (what the EMG filters import)
    import sklearn.cluster
    import sklearn.decomposition

    spent = {"imports of pandas, scipy, scikit-learn": time.perf_counter() - started}
    started = time.perf_counter()
    import opensim  # noqa: F401

    import synergysim.protocol._kernels  # noqa: F401  (numba's import and the compiled loops' load from its cache)

    spent["imports of OpenSim and numba (the loops loaded)"] = time.perf_counter() - started
    from synergysim.simulation import write_study
    from synergysim.study import stages
    from synergysim.study.runner import run_study

    folder = args.data or Path(tempfile.mkdtemp(prefix="synergysim-floor-"))
    study = folder / f"study-{SUBJECTS}x{len(ANGLES)}"
    if not study.exists():
        write_study(study, subjects=SUBJECTS, angles=ANGLES, trials=TRIALS, seed=11)
    parse = [pandas_parse_seconds(study) for _ in range(2)]
    for owner, name, label in ((pandas, "read_csv", "pandas' read_csv"),
                               (scipy.fft, "rfft", "scipy's FFT (the activity spectrogram)"),
                               (numpy.fft, "rfft", "numpy's FFT (the trials' spectra)"),
                               (sklearn.cluster.KMeans, "fit_predict", "scikit-learn's K-means"),
                               (sklearn.decomposition.NMF, "fit_transform", "scikit-learn's NMF (the rank sweep)"),
                               (stages, "_trial_torques", "OpenSim's torque of the natural patterns")):
        _timed(owner, name, label, spent)
    out = folder / "out-floor"
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    run_study(study, out=out, progress="none")
    wall = time.perf_counter() - started
    in_libraries = sum(spent.values())
    result = {"study": str(study), "pandas_parse_s": [round(p, 2) for p in parse], "serial_run_s": round(wall, 2),
              "library_s": {label: round(seconds, 2) for label, seconds in spent.items()},
              "library_total_s": round(in_libraries, 2),
              "library_total_to_parse": round(in_libraries / min(parse), 2),
              "run_to_parse": round(wall / min(parse), 2)}
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"pandas' parse of the study: {min(parse):.2f} s; the serial run: {wall:.2f} s ({result['run_to_parse']}x)\n")
    print("| library calls | wall s |\n|---|---|")
    for label, seconds in spent.items():
        print(f"| {label} | {seconds:.2f} |")
    print(f"| **in all** | **{in_libraries:.2f}** ({result['library_total_to_parse']}x the parse) |")
    return result


if __name__ == "__main__":
    main()
