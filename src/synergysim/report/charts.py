"""The report's figures drawn by the reader's browser: the data each figure shows, in the page.

Each figure is a ``<div class="chart" data-chart="<kind>" data-key="<key>">`` that the page's
script (``charts.js``, on the vendored uPlot, :data:`VENDOR`) draws from the JSON document
:func:`chart_data` builds from the run's tables and stored figure data; the page stays one file
that works offline. The numbers are the tables' (the activations' means per subject and angle, the
torques table's ``active_torque_nm`` and ``measured_torque_nm``, the comparison's means per
subject and angle), so what a figure shows can be checked against the tables beside it. A
localisation figure's arrays are packed (:func:`localisation_chart`): the EMG envelope as 16-bit
integers with a scale per muscle (within 1/65534 of each muscle's largest value), the other
curves as 32-bit floats, the spectrogram as a palette PNG of its dB values in 64 levels
(:data:`PAGE_LEVELS`; the files keep 256).
"""

from __future__ import annotations

import base64
import functools
import io
import json
import math
from importlib import resources

import numpy as np
import pandas as pd

__all__ = ["VENDOR", "chart_data", "chart_script", "leg_chart", "localisation_chart", "page_json"]

#: The vendored plotting library (uPlot 1.6.32, MIT, https://github.com/leeoniya/uPlot; from the
#: npm registry's ``uplot-1.6.32.tgz``), its stylesheet and licence, in ``report/vendor/``.
VENDOR = {"script": "uPlot.iife.min.js", "style": "uPlot.min.css", "licence": "uPlot.LICENSE"}


def _resource(name: str) -> str:
    return resources.files("synergysim.report").joinpath(name).read_text(encoding="utf-8")


def chart_script() -> tuple[str, str]:
    """(stylesheet, script) to inline in the page: uPlot's and the report's own ``charts.js``,
    with uPlot's licence notice kept at the top of its code."""
    licence = _resource(f"vendor/{VENDOR['licence']}").strip().replace("*/", "* /")
    script = (f"/*! uPlot: {licence} */\n" + _resource(f"vendor/{VENDOR['script']}") + "\n"
              + _resource("charts.js"))
    return _resource(f"vendor/{VENDOR['style']}"), script.replace("</script", "<\\/script")


def _number(value):
    """A finite float, or None (JSON's null) for NaN and missing values."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _numbers(values) -> list:
    return [_number(v) for v in values]


def _b64(array: np.ndarray, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


#: Colour levels of a spectrogram in the page: 64 steps of viridis (perceptually uniform, so the
#: steps are even to the eye; van der Walt & Smith 2015) make a PNG about half the size of 256.
PAGE_LEVELS = 64


@functools.lru_cache(maxsize=None)
def _palette(name: str, levels: int) -> tuple[int, ...]:
    """``levels`` colours of matplotlib's colour map ``name`` at the middle of each step, as a
    flat (r, g, b, ...) tuple of 0-255 (a PNG palette)."""
    from matplotlib import colormaps

    colours = colormaps[name]((np.arange(levels) + 0.5) / levels)[:, :3]
    return tuple((colours * 255).round().astype(np.uint8).ravel().tolist())


def _viridis_png(levels: np.ndarray) -> str:
    """``levels`` (uint8 0..255, rows = frequencies, low first) as a palette PNG of
    :data:`PAGE_LEVELS` viridis colours, top row the highest frequency, base64. zlib's level 1:
    these images compress as small at 1 as at Pillow's default 6, in half the time."""
    from PIL import Image

    step = 256 // PAGE_LEVELS
    levels = (np.asarray(levels, np.uint8) // step).astype(np.uint8)
    image = Image.fromarray(levels[::-1], mode="P")
    image.putpalette(list(_palette("viridis", PAGE_LEVELS)))
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=1)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def localisation_chart(data: dict) -> dict:
    """One recording's localisation figure data (:func:`synergysim.report.figure_data.localisation_data`)
    packed for the page (see the module's doc)."""
    emg = np.asarray(data["emg_mv"], float)
    scale = np.abs(emg).max(axis=1) / 32767 if emg.size else np.zeros(0)
    scale[~(scale > 0)] = 1.0
    spectrogram = np.asarray(data["spectrogram_level"])
    low, high = (float(v) for v in data["spectrogram_db_range"])
    times, freqs = np.asarray(data["curve_times_s"], float), np.asarray(data["frequencies_hz"], float)
    return {
        "muscles": [str(m) for m in data["muscles"]],
        "t": _b64(data["times_s"], "<f4"),
        "emg": _b64(np.round(emg / scale[:, None]), "<i2"),
        "scale": scale.tolist(),
        "curve_t": _b64(times, "<f4"),
        "curve": _b64(data["curve"], "<f4"),
        "threshold": _number(data["threshold"]),
        "snr_db": _number(data["snr_db"]),
        "spectrogram": _viridis_png(spectrogram) if spectrogram.size else None,
        "extent": [_number(times[0]), _number(times[-1]), _number(freqs[0]), _number(freqs[-1])] if times.size and freqs.size else None,
        "db_range": [low, high],
        "trials": {"trial": [int(t) for t in data["trial"]], "start_s": _numbers(data["start_s"]),
                   "end_s": _numbers(data["end_s"]), "centre_s": _numbers(data["centre_s"])},
    }


def natural_key(text: str) -> list:
    """Sort key putting ``p2`` before ``p10`` (the digits of a name compared as numbers)."""
    import re

    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(text))]


def _muscles(table) -> list[str]:
    from synergysim.report.figures import _muscles

    return _muscles(table)


def activations_chart(activations: pd.DataFrame) -> dict | None:
    """Per muscle, each subject's mean activation over its trials at each angle (and the sd):
    ``{"angles", "subjects", "muscles": {muscle: {"mean": [[per angle] per subject], "sd"}}}``."""
    if activations is None or activations.empty:
        return None
    summary = (activations.groupby(["muscle", "subject", "knee_angle_deg"], sort=True)["activation"]
               .agg(["mean", "std"]))
    angles = sorted(float(a) for a in activations["knee_angle_deg"].unique())
    subject_keys = sorted(activations["subject"].unique())
    subjects = [str(s) for s in subject_keys]
    full = pd.MultiIndex.from_product([subject_keys, angles], names=["subject", "knee_angle_deg"])
    muscles = {}
    for muscle in _muscles(activations):
        part = summary.loc[muscle].reindex(full)  # subjects x angles, NaN where a subject has no trial
        shape = (len(subject_keys), len(angles))
        muscles[muscle] = {"mean": [_numbers(row) for row in part["mean"].to_numpy().reshape(shape)],
                           "sd": [_numbers(row) for row in part["std"].to_numpy().reshape(shape)]}
    return {"angles": angles, "subjects": subjects, "muscles": muscles}


def torques_chart(torques: pd.DataFrame, submaximal: pd.DataFrame | None) -> dict | None:
    """Per subject, every trial (by angle, then trial) with the model's active torque
    (``active_torque_nm``, issue 18; ``muscle_torque_nm`` for an older run), its muscle torque,
    the measured torque (plateau minus rest) when the study has one, and whether it was flagged
    sub-maximal."""
    from synergysim.report.figures import torque_column

    if torques is None or torques.empty:
        return None
    method = torques["method"].iloc[0]
    data = torques[torques["method"] == method]
    flagged = set()
    if submaximal is not None and len(submaximal) and "submaximal" in submaximal:
        flagged = {(r.recording, int(r.trial)) for r in submaximal[submaximal["submaximal"].astype(bool)].itertuples()}
    column = torque_column(data)
    has_measured = "measured_torque_nm" in data and data["measured_torque_nm"].notna().any()
    subjects = []
    for subject in sorted(data["subject"].astype(str).unique(), key=natural_key):
        part = data[data["subject"].astype(str) == subject].sort_values(["knee_angle_deg", "trial", "recording"])
        group = np.cumsum(np.r_[0, np.diff(part["knee_angle_deg"].to_numpy(float)) != 0])  # each angle's trials, a gap between
        subjects.append({
            "subject": subject,
            "x": (np.arange(len(part)) + 0.8 * group).tolist(),
            "recording": part["recording"].astype(str).tolist(),
            "trial": [int(t) for t in part["trial"]],
            "angle": _numbers(part["knee_angle_deg"]),
            "model": _numbers(part[column]),
            "muscle": _numbers(part["muscle_torque_nm"]) if "muscle_torque_nm" in part else None,
            "measured": _numbers(part["measured_torque_nm"]) if has_measured else None,
            "submaximal": [(r, int(t)) in flagged for r, t in zip(part["recording"], part["trial"])],
        })
    return {"method": str(method), "column": column, "subjects": subjects}


def natural_vs_evolved_chart(evolved: pd.DataFrame, comparison: pd.DataFrame, *, max_panels: int = 4) -> dict | None:
    """The trials :func:`synergysim.report.figures.natural_vs_evolved_figure` shows (the first
    run; one trial per angle), each with its natural and evolved activation per muscle and the
    torques and similarity of the comparison table."""
    if evolved is None or comparison is None or evolved.empty or comparison.empty:
        return None
    first = evolved[evolved["run"] == evolved["run"].min()]
    angle_of = dict(zip(first["recording"], first["knee_angle_deg"].astype(float)))
    chosen, seen = [], set()
    for recording, trial in dict.fromkeys(zip(first["recording"], first["trial"])):
        angle = angle_of[recording]
        if angle not in seen:
            chosen.append((recording, trial))
            seen.add(angle)
        if len(chosen) == max_panels:
            break
    panels = []
    shown = first[first["recording"].isin([r for r, _ in chosen])]
    for recording, trial in chosen:
        part = shown[(shown["recording"] == recording) & (shown["trial"] == trial)]
        muscles = _muscles(part)
        part = part.set_index("muscle").loc[muscles]
        row = comparison[(comparison["recording"] == recording) & (comparison["trial"] == trial)].iloc[0]
        panels.append({"recording": str(recording), "trial": int(trial), "subject": str(row["subject"]),
                       "angle": _number(row["knee_angle_deg"]), "muscles": muscles,
                       "natural": _numbers(part["natural"]), "evolved": _numbers(part["evolved"]),
                       "target_torque_nm": _number(row["target_torque_nm"]),
                       "evolved_torque_nm": _number(row["evolved_torque_nm"]),
                       "cosine_similarity": _number(row["cosine_similarity"])})
    return {"panels": panels}


def similarity_chart(similarity: pd.DataFrame) -> dict | None:
    """Per subject, the mean cosine similarity and Pearson r of natural and evolved patterns at
    each angle (the report's similarity table: ``cosine_mean``, ``pearson_mean``)."""
    if similarity is None or similarity.empty:
        return None
    angles = sorted(float(a) for a in similarity["knee_angle_deg"].unique())
    subjects = [str(s) for s in sorted(similarity["subject"].unique())]
    cells = similarity.set_index(["subject", "knee_angle_deg"])  # one row per subject and angle
    series = {column: [_numbers(row) for row in cells[column].unstack("knee_angle_deg")
                       .reindex(index=sorted(similarity["subject"].unique()), columns=angles).to_numpy()]
              for column in ("cosine_mean", "pearson_mean")}
    return {"angles": angles, "subjects": subjects, **series}


def correlations_chart(correlations: pd.DataFrame) -> dict | None:
    """Pearson r of each muscle's activation with the angle, per subject and pooled (Fig. 8)."""
    if correlations is None or correlations.empty:
        return None
    muscles = _muscles(correlations)
    subjects = list(dict.fromkeys(correlations["subject"].astype(str)))
    values = []
    for subject in subjects:
        part = correlations[correlations["subject"].astype(str) == subject].set_index("muscle")
        values.append([_number(part["r"].get(m)) for m in muscles])
    return {"muscles": muscles, "subjects": subjects, "r": values}


def spectrum_chart(spectrum: dict | None) -> dict | None:
    """The averaged spectrum (V) and the cut-off (Hz), the heuristic's amplitude threshold when it
    has one (``figures/spectrum.npz``, :func:`synergysim.report.figure_data.spectrum_data`)."""
    if not spectrum or "frequencies_hz" not in spectrum:
        return None
    freqs = np.asarray(spectrum["frequencies_hz"], float)
    keep = freqs <= 600
    return {"frequencies_hz": _numbers(freqs[keep]), "amplitude": _numbers(np.asarray(spectrum["amplitude"], float)[keep]),
            "cutoff_hz": _number(spectrum.get("cutoff_hz")), "threshold": _number(spectrum.get("threshold"))}


def synergies_chart(synergies: pd.DataFrame, synergy_vaf: pd.DataFrame | None, vaf_threshold) -> dict | None:
    """The pooled synergies' weights per muscle and the VAF against the number of synergies per
    scope (the chosen number of each)."""
    if synergies is None or synergies.empty:
        return None
    pooled = synergies[synergies["scope"] == "pooled"]
    weights = []
    for index in sorted(int(s) for s in pooled["synergy"].unique()):
        part = pooled[pooled["synergy"] == index]
        weights.append({"synergy": index, "muscles": part["muscle"].astype(str).tolist(), "weight": _numbers(part["weight"])})
    vaf = []
    if synergy_vaf is not None and len(synergy_vaf):
        ranks = sorted(int(r) for r in synergy_vaf["n_synergies"].unique())
        for scope, part in synergy_vaf.groupby("scope", sort=False):
            part = part.set_index("n_synergies")
            chosen = part.index[part["chosen"].astype(bool)].tolist()
            vaf.append({"scope": str(scope), "vaf": [_number(part["vaf"].get(r)) for r in ranks],
                        "chosen": int(chosen[0]) if chosen else None})
    else:
        ranks = []
    return {"weights": weights, "ranks": ranks, "vaf": vaf, "threshold": _number(vaf_threshold)}


def similarity_table(comparison: pd.DataFrame) -> pd.DataFrame:
    """Per subject and angle: trials, the largest torque error, the mean cosine similarity and
    Pearson r, the agonists' share natural and evolved (the report's table under the figure)."""
    if comparison is None or comparison.empty:
        return pd.DataFrame()
    share = "quadriceps_share" if "quadriceps_share_natural" in comparison else "agonist_share"
    return comparison.groupby(["subject", "knee_angle_deg"], sort=True).agg(
        trials=("trial", "count"), torque_error_pct_max=("torque_error_pct", "max"),
        cosine_mean=("cosine_similarity", "mean"), pearson_mean=("pearson_r", "mean"),
        **{f"{share}_natural": (f"{share}_natural", "mean"),
           f"{share}_evolved": (f"{share}_evolved", "mean")}).reset_index()


def _hex(rgb) -> str:
    return "#" + "".join(f"{int(round(float(c) * 255)):02x}" for c in rgb[:3])


#: Colours of the leg picture's activation bar (matplotlib's coolwarm at these activations).
LEG_BAR_STOPS = 11


def leg_chart(leg: dict | None) -> dict | None:
    """The leg picture (the paper's Fig. 5, :func:`synergysim.model.picture.draw_leg`'s) as the
    page draws it (an SVG, ``charts.js``), from the run's ``leg_geometry.json``: the bones' chain
    and joint centres, each muscle's path (m, ground frame) with its activation and colour
    (matplotlib's coolwarm, blue 0 to red 1, as the PNG), the channel that names it and where
    (draw_leg's anchor along the path and the segment's normal, stacked where names crowd), the
    bed, the counter torque (N·m) and the title; ``None`` without a document."""
    if not leg:
        return None
    from matplotlib import colormaps

    from synergysim.model.picture import label_place

    geometry = leg["geometry"]
    joints = {key: [float(v) for v in xy] for key, xy in geometry["joints"].items()}
    values, labels = geometry.get("activations", {}), geometry.get("labels", {})
    coolwarm = colormaps["coolwarm"]
    muscles, placed = [], []
    for name, points in geometry["muscles"].items():
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        activation = float(values.get(name, 0.0))
        label = labels.get(name)
        muscle = {"name": str(name), "points": points.tolist(), "activation": activation,
                  "colour": _hex(coolwarm(min(max(activation, 0.0), 1.0))), "label": label}
        if label is not None:  # named beside its path, as draw_leg does
            anchor, normal, offset = label_place(joints, points, label, placed)
            muscle.update(anchor=[float(v) for v in anchor], normal=[float(v) for v in normal], offset=offset)
        muscles.append(muscle)
    chain = [joints[k] for k in ("hip", "knee", "ankle", "toe") if k in joints]
    bed = None
    if "hip" in joints and "knee" in joints and geometry.get("bed", True):
        hip, knee = joints["hip"], joints["knee"]
        bed = [hip[0] - 0.6, hip[0] + 0.8 * (knee[0] - hip[0]), hip[1] - 0.12, hip[1] - 0.08]
    every = np.vstack([np.asarray(chain, float).reshape(-1, 2), *[np.asarray(m["points"]).reshape(-1, 2) for m in muscles]])
    low, high = every.min(axis=0) - 0.12, every.max(axis=0) + 0.12
    return {"title": f"subject {leg['subject']}, {leg['knee_angle_deg']:g}° trial {leg['trial']}: "
                     f"muscle torque {leg['muscle_torque_nm']:.0f} N·m (the strongest trial)",
            "joint": str(geometry.get("joint", "knee")), "joints": joints, "chain": chain, "muscles": muscles,
            "bed": bed, "counter_torque_nm": _number(leg.get("counter_torque_nm")),
            "bounds": [float(low[0]), float(low[1]), float(high[0]), float(high[1])],
            "bar": [_hex(coolwarm(v)) for v in np.linspace(0.0, 1.0, LEG_BAR_STOPS)]}


def chart_data(tables: dict, *, spectrum: dict | None, localisation: dict, labels: dict, config: dict,
               leg: dict | None = None) -> dict:
    """The page's figure data: ``{"labels", "localisation": {recording: packed}, "activations",
    "torques", "natural_vs_evolved", "similarity", "correlations", "spectrum", "synergies",
    "leg"}`` (a figure without data is ``null``; ``leg`` the run's ``leg_geometry.json``,
    :func:`leg_chart`)."""
    empty = pd.DataFrame()
    get = lambda name: tables.get(name, empty)  # noqa: E731
    return {
        "labels": labels,
        "localisation": {name: localisation_chart(data) for name, data in localisation.items()},
        "activations": activations_chart(get("activations")),
        "torques": torques_chart(get("torques"), tables.get("submaximal")),
        "natural_vs_evolved": natural_vs_evolved_chart(get("evolved"), get("comparison")),
        "similarity": similarity_chart(similarity_table(get("comparison"))),
        "correlations": correlations_chart(get("correlations")),
        "spectrum": spectrum_chart(spectrum),
        "synergies": synergies_chart(get("synergies"), tables.get("synergy_vaf"),
                                     (config.get("synergies") or {}).get("vaf_threshold")),
        "leg": leg_chart(leg),
    }


def page_json(document: dict) -> str:
    """``document`` as JSON safe inside a ``<script type="application/json">`` element."""
    text = json.dumps(document, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
