"""Benchmark of issue 22 item 3 (activity location halved): the localisation and the recording
stage's activity part per recording, before and after, in one run on one machine.

*Before* is measured in the same process: the localisation with its spectrogram taken with
``activity_spectrogram(..., nfft="nperseg")`` (the segments not zero-padded: main before issue 22,
bit for bit, as ``tests/emg/test_trials.py`` holds; :func:`_unpadded`) and, for the activity part
of a study's recording unit (the localisation, then ``recording_activity`` with those trials:
the channels' quality and the paper's feature spectra), :func:`_unit_before`: main's feature loop
with its two spectra per channel and trial (one in ``frequency_weighted_curve``, one in
``spectrum_sum``). *After* is this checkout: segments zero-padded to ``scipy.fft.next_fast_len``
and one spectrum per channel and trial.

Recordings: ``simulate_recording`` (the synthetic study's generator; nothing read from disk), one
per sampling rate of the synthetic paper-scale study (1e6 / 500, 506, 512, 519, 520 and 526 us:
2000, 1976.3, 1953.1, 1926.8, 1923.1 and 1901.1 Hz; 0.25 s segments of 500, 494, 488, 482, 481
and 475 samples), 7 channels, 6 trials of 5 s with 4 s rests (about 56 s, the study's size),
subject p1..p6 at 60 degrees, seed 11; the EMG array column-major, as a study's recordings read from
Leeds CSV files hold it (the spectrogram's channels are then strided rows).

Each workload runs ``--repeats`` times per recording and round, before and after alternating,
``--rounds`` rounds; per recording the fastest pass (CPU time of the process: the machine is
shared, other programs' load counts less; wall times are in the JSON too) is kept. The answers are
compared: the activity part's feature curves and spectrum sums must be equal to the last bit for
the same trials, and the trials of before and after are reported (start/end moved, the SNR's
change).

Run: ``python benchmarks/bench_localisation.py [--rounds 3] [--repeats 5] [--json PATH]``.
Prints Markdown for benchmarks/README.md and writes ``bench_localisation.json`` beside this script.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PERIODS_US = (500, 506, 512, 519, 520, 526)
#: Recordings per sample period in the paper-scale synthetic study (``write_study(subjects=17,
#: angles=(0, 20, 60, 90), trials=6, seed=11)``, 68 recordings): the study-weighted ratio.
STUDY_MIX = {500: 9, 506: 10, 512: 8, 519: 16, 520: 16, 526: 9}


def _recordings():
    from synergysim.simulation import simulate_recording

    out = []
    for i, period in enumerate(PERIODS_US):
        recording, truth = simulate_recording(subject=f"p{i + 1}", knee_angle_deg=60, seed=11, rate_hz=1e6 / period,
                                              rest_s=4.0, trial_s=5.0)
        recording.emg = np.asfortranarray(recording.emg)  # column-major, as the Leeds CSV reader gives
        out.append((recording, truth))
    return out


@contextlib.contextmanager
def _unpadded():
    """main's localisation: the activity spectrogram with ``nfft="nperseg"`` (segments not
    zero-padded), which is main's spectrogram bit for bit (``tests/emg/test_trials.py``)."""
    from synergysim.emg import trials

    padded = trials.activity_spectrogram
    trials.activity_spectrogram = lambda *args, nfft=None, **options: padded(*args, nfft="nperseg", **options)
    try:
        yield
    finally:
        trials.activity_spectrogram = padded


def _locate_before(recording, **options):
    from synergysim.emg.trials import locate_recording_activity

    with _unpadded():
        return locate_recording_activity(recording, **options)


def _unit_before(recording, rid, options):
    """What a study's recording unit does for the activity (``study.stages._recording_part``: the
    localisation, then ``recording_activity`` with its trials) as main did it before issue 22:
    the localisation unpadded, the quality, and each trial's spectrum taken once per trial for the
    feature curves and again per channel for the average spectrum (main's loop, paper method)."""
    from synergysim.emg.activations import RecordingActivity
    from synergysim.emg.quality import recording_quality

    found = _locate_before(recording)
    used = list(recording.muscles)
    recording.require_muscles(used)
    notes = [f"{rid}: warning: {text}" for text in recording.warnings]
    quality = recording_quality(recording, **(options["quality"] or {}))
    quality.insert(0, "recording", rid)
    flag_of = dict(zip(quality["muscle"], quality["flag"]))
    activity = RecordingActivity(rid, recording.subject, recording.knee_angle_deg, recording.position, used,
                                 list(found.trials), flag_of, quality, notes, float(recording.rate_hz))
    return _features_before(recording, activity, float(options["low_hz"]))


def _row_major(recording):
    """A copy of ``recording`` whose EMG array is row-major (the same values)."""
    import copy

    other = copy.copy(recording)
    other.emg = np.ascontiguousarray(recording.emg)
    return other


def _unit_after(recording, rid, options):
    """The same with this checkout's code."""
    from synergysim.emg.activations import recording_activity
    from synergysim.emg.trials import locate_recording_activity

    found = locate_recording_activity(recording)
    return recording_activity(recording, rid, options, trials=found.trials)


def _features_before(recording, activity, low_hz):
    """main's feature loop (paper method, no given cut-off) on ``activity``'s trials."""
    from synergysim.emg.activations import MIN_TRIAL_SAMPLES, _trial_samples
    from synergysim.emg.features import frequency_weighted_curve
    from synergysim.emg.filters import remove_dc
    from synergysim.emg.spectrum import spectrum_sum

    rate, used, flag_of = recording.rate_hz, activity.muscles, activity.flags
    emg = remove_dc(np.vstack([recording.channel(m) for m in used]))
    segments = []
    for trial in activity.trials:
        first, last = _trial_samples(trial, rate, recording.n_samples)
        part = emg[:, first:last]
        for row, muscle in enumerate(used):
            if flag_of[muscle] != "flat" and last - first >= MIN_TRIAL_SAMPLES:
                segments.append(part[row])
        activity.curves[trial.index] = frequency_weighted_curve(part, rate, low_hz=low_hz)[1]
    activity.spectrum = spectrum_sum(segments, rate)
    return activity


def _timed(function):
    wall, cpu = time.perf_counter(), time.process_time()
    result = function()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, default=HERE / "bench_localisation.json")
    args = parser.parse_args(argv)

    import dataclasses

    from synergysim.emg.activations import activation_options
    from synergysim.emg.trials import locate_recording_activity

    recordings = _recordings()
    options = activation_options()
    workloads = {
        "locate": (lambda rec: _locate_before(rec),
                   lambda rec: locate_recording_activity(rec)),
        "activity": (lambda rec: _unit_before(rec, "r", options), lambda rec: _unit_after(rec, "r", options),
                     # what if the reader gave the EMG row-major (the quality's std reads each channel
                     # contiguously; another area's change, and the quality table's std_v changes bits)
                     lambda rec: _unit_after(_row_major(rec), "r", options)),
    }
    for recording, _ in recordings:  # warm up: imports, threadpoolctl's scan, caches
        for sides in workloads.values():
            for side in sides:
                side(recording)
    best = {(w, side, i): [np.inf, np.inf] for w, sides in workloads.items() for side in range(len(sides))
            for i in range(len(recordings))}
    answers = {}
    loads = [os.getloadavg()[0]]
    for _ in range(args.rounds):
        for i, (recording, _) in enumerate(recordings):
            for name, sides in workloads.items():
                for side in range(len(sides)):  # before, after, interleaved
                    for _ in range(args.repeats):
                        answer, wall, cpu = _timed(lambda: sides[side](recording))
                        slot = best[(name, side, i)]
                        slot[0], slot[1] = min(slot[0], wall), min(slot[1], cpu)
                    answers[(name, side, i)] = answer
        loads.append(os.getloadavg()[0])

    rows = []
    for i, (recording, truth) in enumerate(recordings):
        before, after = answers[("locate", 0, i)], answers[("locate", 1, i)]
        part = answers[("activity", 1, i)]
        # the same trials through main's feature loop: the same bits
        again = _features_before(recording, dataclasses.replace(part, curves={}, spectrum=None), float(options["low_hz"]))
        same_bits = (all(np.array_equal(again.curves[k], part.curves[k]) for k in part.curves)
                     and all(np.array_equal(a, b) for a, b in zip(again.spectrum[:2], part.spectrum[:2]))
                     and again.spectrum[2] == part.spectrum[2])
        moved = [max(abs(a.start_s - b.start_s), abs(a.end_s - b.end_s)) for a, b in zip(before.trials, after.trials)]
        centre_error = [abs(t.centre_s - g["centre_s"]) for t, g in zip(after.trials, truth["trials"])]
        rows.append({
            "rate_hz": recording.rate_hz, "nperseg": after.nperseg, "nfft_before": after.nperseg, "nfft": after.nfft,
            "n_samples": recording.n_samples, "n_channels": len(recording.muscles),
            "locate_s": {"before": best[("locate", 0, i)][1], "after": best[("locate", 1, i)][1]},
            "activity_s": {"before": best[("activity", 0, i)][1], "after": best[("activity", 1, i)][1],
                           "after_row_major": best[("activity", 2, i)][1]},
            "wall_locate_s": {"before": best[("locate", 0, i)][0], "after": best[("locate", 1, i)][0]},
            "wall_activity_s": {"before": best[("activity", 0, i)][0], "after": best[("activity", 1, i)][0]},
            "n_trials": {"before": len(before.trials), "after": len(after.trials), "truth": len(truth["trials"])},
            "trials_moved": sum(m > 0 for m in moved) + abs(len(before.trials) - len(after.trials)),
            "max_edge_move_s": max(moved, default=0.0),
            "snr_db": {"before": before.snr_db, "after": after.snr_db},
            "max_centre_error_s_after": max(centre_error, default=float("nan")),
            "feature_bits_equal": bool(same_bits),
        })
    summary = {}
    for key in ("locate_s", "activity_s"):
        b = [r[key]["before"] for r in rows]
        a = [r[key]["after"] for r in rows]
        weights = [STUDY_MIX[period] for period in PERIODS_US]
        study_b = sum(w * x for w, x in zip(weights, b)) / sum(weights)
        study_a = sum(w * x for w, x in zip(weights, a)) / sum(weights)
        summary[key] = {"before_median": statistics.median(b), "after_median": statistics.median(a),
                        "ratio_median": statistics.median(x / y for x, y in zip(a, b)),
                        "study_before": study_b, "study_after": study_a, "study_ratio": study_a / study_b}
        if key == "activity_s":
            c = [r[key]["after_row_major"] for r in rows]
            study_c = sum(w * x for w, x in zip(weights, c)) / sum(weights)
            summary[key].update(study_after_row_major=study_c, study_ratio_row_major=study_c / study_b)
    result = {"benchmark": "bench_localisation", "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
              "rounds": args.rounds, "repeats": args.repeats, "clock": "process CPU time, best pass",
              "load_average_1min": loads, "python": sys.version.split()[0], "machine": platform.machine(),
              "cpus": os.cpu_count(), "numpy": np.__version__, "scipy": __import__("scipy").__version__,
              "study_mix": {str(k): v for k, v in STUDY_MIX.items()}, "recordings": rows, "summary": summary}
    args.json.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")

    print("| rate (Hz) | segment -> FFT | localise before | after | ratio | activity part before | after | ratio |"
          " trials moved | SNR change (dB) | bits equal |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        lb, la = r["locate_s"]["before"], r["locate_s"]["after"]
        ab, aa = r["activity_s"]["before"], r["activity_s"]["after"]
        print(f"| {r['rate_hz']:.1f} | {r['nperseg']} -> {r['nfft']} | {lb * 1e3:.1f} ms | {la * 1e3:.1f} ms | "
              f"{la / lb:.2f} | {ab * 1e3:.1f} ms | {aa * 1e3:.1f} ms | {aa / ab:.2f} | {r['trials_moved']} | "
              f"{r['snr_db']['after'] - r['snr_db']['before']:+.3f} | {'yes' if r['feature_bits_equal'] else 'NO'} |")
    for key, label in (("locate_s", "localise"), ("activity_s", "activity part")):
        s = summary[key]
        print(f"\n{label}: the paper-scale study's mix of rates {s['study_before'] * 1e3:.1f} -> "
              f"{s['study_after'] * 1e3:.1f} ms per recording, {s['study_ratio']:.2f}x; median over the rates "
              f"{s['before_median'] * 1e3:.1f} -> {s['after_median'] * 1e3:.1f} ms (ratio {s['ratio_median']:.2f})")
    s = summary["activity_s"]
    print(f"activity part with a row-major EMG array (the reader's layout changed): {s['study_after_row_major'] * 1e3:.1f} "
          f"ms per recording, {s['study_ratio_row_major']:.2f}x")
    print(f"load average (1 min) during the run: {min(loads):.1f}-{max(loads):.1f}")
    return 0 if all(r["feature_bits_equal"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
