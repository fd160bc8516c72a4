"""Benchmark of the per-recording unit's parts (issue 13): reading a Leeds CSV, localising its
trials and drawing its localisation figure, before and after, against pandas' own parse of the
same file.

Run: ``python benchmarks/bench_recording_unit.py [--study DIR] [--files N] [--repeats R] [--json PATH]``.
DIR holds Leeds-layout CSVs (default: a synthetic study written to a temporary folder by
``write_study(subjects=1, angles=(0, 20, 60, 90), trials=6, seed=11)``); the first N files
(sorted by path, default 8) are measured, each stage R times (default 5) interleaved, the fastest
of the R kept per file (the machine is shared: the minimum is the cost, the rest is other
people's load). Prints a Markdown table (paste it into benchmarks/README.md) and writes the raw
results to ``benchmarks/bench_recording_unit.json`` (beside this script) or PATH.

"Before" is measured in the same run: reading through the table parser's checked path (the
parser as it was before the fast path, ``_table._checked_table``, which now runs only for a table
with a problem), and the figure drawn by a copy of the earlier ``trial_localisation_figure`` and
``figure_png`` (below). The report-size estimate uses the report's own thumbnail function.
"""

from __future__ import annotations

import argparse
import io
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _figure_before(recording, localisation, *, max_points: int = 4000):
    """``report.figures.trial_localisation_figure`` before issue 13 (verbatim)."""
    from synergysim.report.figures import _subplots

    figure, axes = _subplots(3, 1, figsize=(8, 5.4), sharex=True, layout=None)
    times, freqs = np.asarray(localisation.times_s), np.asarray(localisation.frequencies_hz)
    power = np.asarray(localisation.spectrogram)
    axes[0].imshow(10 * np.log10(power + np.finfo(float).tiny), origin="lower", aspect="auto", cmap="viridis",
                   extent=(times[0], times[-1], freqs[0], freqs[-1]), interpolation="nearest")
    axes[0].set_ylabel("Hz")
    axes[0].set_ylim(0, min(freqs.max(), 500))
    axes[0].set_title("summed activity spectrogram (dB)", fontsize=9)
    axes[1].plot(times, localisation.curve, lw=0.8)
    axes[1].axhline(localisation.threshold, color="tab:red", ls="--", lw=0.8, label="threshold")
    axes[1].set_ylabel("activity")
    axes[1].set_title(f"activity curve (SNR {localisation.snr_db:.0f} dB)", fontsize=9)
    axes[1].legend(fontsize=7, loc="upper right")
    step = max(1, recording.n_samples // max_points)
    t = recording.times()[::step]
    for row, muscle in enumerate(recording.muscles):
        axes[2].plot(t, recording.emg[row, ::step] * 1e3, lw=0.4, label=muscle)
    for trial in localisation.trials:
        for axis in axes[1:]:
            axis.axvspan(trial.start_s, trial.end_s, color="tab:orange", alpha=0.15)
        axes[2].plot([trial.centre_s], [0.0], marker="x", color="k", ms=8, mew=2)
    axes[2].set_ylabel("EMG (mV)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=6, ncol=len(recording.muscles), loc="upper right")
    axes[2].set_title(f"EMG with the {len(localisation.trials)} trials found (spans shaded, centres x)", fontsize=9)
    figure.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.08, hspace=0.45)
    return figure


def _png_before(figure, *, dpi: int = 80) -> bytes:
    """``report.figures.figure_png`` before issue 13 (Pillow's default compression)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _read_before(path):
    """``synergysim.io.read`` with the table parser's fast path off (every check run first)."""
    from synergysim.io import _table, read

    fast = _table._clean_table
    _table._clean_table = lambda raw, **options: None
    try:
        return read(path)
    finally:
        _table._clean_table = fast


def _thumbnail_png(path: Path, *, width: int = 480, colours: int = 64) -> bytes:
    """The localisation PNG as the report's thumbnail was made before issue 22 (the report now
    draws the figure in the browser): scaled to ``width`` pixels with a palette of ``colours``."""
    import io

    from PIL import Image

    with Image.open(path) as image:
        small = image.convert("RGB")
    if small.width > width:
        small = small.resize((width, max(1, round(small.height * width / small.width))), Image.Resampling.LANCZOS)
    buffer = io.BytesIO()
    small.quantize(colors=colours, method=Image.Quantize.FASTOCTREE).save(buffer, format="PNG")
    return buffer.getvalue()


def _timed(function) -> tuple[float, object]:
    start = time.perf_counter()
    value = function()
    return time.perf_counter() - start, value


def bench(files: list[Path], *, repeats: int, dpi: int = 80) -> dict:
    import pandas as pd

    from synergysim.emg.trials import locate_recording_activity
    from synergysim.io import read
    from synergysim.report.figure_data import localisation_data
    from synergysim.report.figures import figure_png
    from synergysim.report.figures import trial_localisation_figure as from_data

    def trial_localisation_figure(recording, localisation, figure=None):  # the figure from the data a run keeps (issue 22)
        return from_data(localisation_data(recording, localisation), figure=figure)

    stages = ("pandas_parse", "read_before", "read_after", "localise", "figure_before", "figure_after",
              "figure_after_reused")
    per_file, sizes = [], {"png_before": [], "png_after": [], "thumbnail_before": [], "thumbnail_after": []}
    reused = None
    with tempfile.TemporaryDirectory() as scratch:
        for path in files:
            best = dict.fromkeys(stages, float("inf"))
            for _ in range(repeats):
                for stage in stages:
                    if stage == "pandas_parse":
                        seconds, _ = _timed(lambda: pd.read_csv(path))
                    elif stage == "read_before":
                        seconds, before = _timed(lambda: _read_before(path))
                    elif stage == "read_after":
                        seconds, recording = _timed(lambda: read(path))
                        assert np.array_equal(recording.emg.view(np.uint64), before.emg.view(np.uint64))
                    elif stage == "localise":
                        seconds, localisation = _timed(lambda: locate_recording_activity(recording))
                    elif stage == "figure_before":
                        seconds, png_before = _timed(lambda: _png_before(_figure_before(recording, localisation), dpi=dpi))
                    elif stage == "figure_after":
                        seconds, png_after = _timed(lambda: figure_png(trial_localisation_figure(recording, localisation),
                                                                       dpi=dpi))
                    else:  # one Figure drawn again for each recording (trial_localisation_figure(figure=...))
                        seconds, reused = _timed(lambda: trial_localisation_figure(recording, localisation, figure=reused))
                        more, _ = _timed(lambda: figure_png(reused, dpi=dpi))
                        seconds += more
                    best[stage] = min(best[stage], seconds)
            for name, png in (("before", png_before), ("after", png_after)):
                target = Path(scratch) / f"{name}.png"
                target.write_bytes(png)
                sizes[f"png_{name}"].append(len(png))
                sizes[f"thumbnail_{name}"].append(len(_thumbnail_png(target)))
            per_file.append({"file": path.name, "bytes": path.stat().st_size, "n_samples": recording.n_samples,
                             **best})
            print(f"{path.name}: " + ", ".join(f"{k} {v:.4f} s" for k, v in best.items()), file=sys.stderr)
    median = {stage: statistics.median(row[stage] for row in per_file) for stage in stages}
    mean_size = {k: statistics.mean(v) for k, v in sizes.items()}
    # the report embeds the first 4 localisation figures whole and thumbnails of the rest
    report_mb = {name: (4 * mean_size[f"png_{name}"] + 64 * mean_size[f"thumbnail_{name}"]) * 4 / 3 / 1e6
                 for name in ("before", "after")}
    return {"files": per_file, "median_s": median, "mean_bytes": mean_size,
            "localisation_in_68_recording_report_mb": report_mb}


def _table(result: dict) -> str:
    m = result["median_s"]
    parse = m["pandas_parse"]
    rows = [
        ("read (`synergysim.io.read`)", m["read_before"], m["read_after"]),
        ("localise (`locate_recording_activity`)", m["localise"], m["localise"]),
        ("figure (`trial_localisation_figure` + `figure_png`)", m["figure_before"], m["figure_after"]),
        ("figure, one Figure reused (`figure=`)", None, m["figure_after_reused"]),
    ]
    lines = ["| per recording | before | after | after / pandas' parse |", "|---|---|---|---|",
             f"| pandas `read_csv` (the baseline) | {parse:.3f} s | {parse:.3f} s | 1.0× |"]
    for name, before, after in rows:
        lines.append(f"| {name} | {'' if before is None else f'{before:.3f} s'} | {after:.3f} s | {after / parse:.1f}× |")
    total_before = m["read_before"] + m["localise"] + m["figure_before"]
    total_after = m["read_after"] + m["localise"] + m["figure_after"]
    lines.append(f"| read + localise + figure | {total_before:.3f} s | {total_after:.3f} s | {total_after / parse:.1f}× |")
    b = result["mean_bytes"]
    report = result["localisation_in_68_recording_report_mb"]
    lines.append("")
    lines.append(f"PNG {b['png_before'] / 1e3:.0f} kB before, {b['png_after'] / 1e3:.0f} kB after; report thumbnail "
                 f"{b['thumbnail_before'] / 1e3:.0f} kB / {b['thumbnail_after'] / 1e3:.0f} kB; the localisation "
                 f"figures of a 68-recording report (4 whole, 64 thumbnails, base64): {report['before']:.1f} MB / "
                 f"{report['after']:.1f} MB.")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=None)
    parser.add_argument("--files", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, default=Path(__file__).with_suffix(".json"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        study = args.study
        if study is None:
            from synergysim.simulation import write_study

            study = Path(scratch) / "study"
            write_study(study, subjects=1, angles=(0, 20, 60, 90), trials=6, seed=11)
        files = sorted(study.rglob("*.csv"))[: args.files]
        if not files:
            parser.error(f"no CSV files under {study}")
        result = bench(files, repeats=args.repeats)
    import matplotlib
    import pandas as pd

    result.update(study=str(args.study or "synthetic: write_study(subjects=1, angles=(0, 20, 60, 90), trials=6, seed=11)"),
                  repeats=args.repeats, when=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                  python=platform.python_version(), pandas=pd.__version__, matplotlib=matplotlib.__version__,
                  numpy=np.__version__)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
