"""OUT/report.html: one self-contained page from a run's stored results, that works offline.

The report reads only what the run wrote (tables, ``figures/`` with each recording's localisation
data, ``extras.json``, ``provenance.json``, ``leg_geometry.json``; see
:mod:`synergysim.report.results`); it recomputes nothing, so ``write_report(out)`` can be run again
on an old folder. Its charts (trial localisation, spectrum, activations, correlations, torques,
natural vs evolved, similarity, synergies, and the leg picture from ``leg_geometry.json``) are
drawn by the reader's browser from the figures' data in the page (:mod:`synergysim.report.charts`,
on the vendored uPlot; the leg as an SVG); the calibration and closed-loop figures are embedded as
PNG (the run's file when it wrote one, else drawn here).
Sections mirror the results of Feldotto et al. (2022).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import pandas as pd

from synergysim._atomic import atomic_write_text
from synergysim.report.results import read_document, read_tables

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1100px;padding:0 1.2em 3em;color:#222;line-height:1.45}
h1{margin-top:1em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}th,td{border:1px solid #ddd;padding:.2em .5em;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
img{max-width:100%;height:auto;display:block;margin:.5em 0}
nav a{margin-right:.8em}.note{color:#666;font-size:.9em}.bad{color:#b00020;font-weight:600}.ok{color:#0a7a28;font-weight:600}
details{margin:.4em 0}summary{cursor:pointer}pre{background:#f7f7f7;padding:.6em;overflow:auto;font-size:.8em}
.scroll{overflow-x:auto}.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(240px,1fr));gap:.8em}.kv td{text-align:left}
.chart{margin:.5em 0}.chart-panel{display:inline-block;vertical-align:top;margin:0 .6em .6em 0}.chart-title{font-size:.85em;font-weight:600;margin:.3em 0 0}
.uplot .u-legend{font-size:.78em;text-align:left}
.calibration-parameters td,.calibration-parameters th{text-align:left;vertical-align:top}.calibration-parameters td.status{min-width:18em}
.calibration-parameters td.value,.calibration-parameters td.interval,.calibration-parameters td.num{text-align:right;white-space:nowrap}
"""

SECTIONS = (
    ("glance", "The study at a glance"),
    ("trials", "Trial localisation"),
    ("spectrum", "Spectrum and cut-off"),
    ("activations", "Activations"),
    ("correlations", "Muscle-angle correlations"),
    ("torques", "Knee torque per trial"),
    ("calibration", "Calibration against the dynamometer"),
    ("evolved", "Natural vs evolved patterns"),
    ("synergies", "Synergies and VAF"),
    ("leg", "The leg"),
    ("failures", "Failures"),
    ("provenance", "Provenance"),
)

#: The calibration section's title when the legs were calibrated to normative values.
NORMATIVE_TITLE = "Calibration to normative values"


def _image(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _figure(out: Path, name: str, alt: str, draw=None, *, dpi: int = 80) -> str:
    """A PNG figure in the page: the run's ``figures/<name>.png`` when it wrote one, else ``draw()``
    (a matplotlib Figure, or None) drawn now at ``dpi`` and embedded (no file written)."""
    path = out / "figures" / f"{name}.png"
    if path.exists():
        return _image(path, alt)
    figure = draw() if draw is not None else None
    if figure is None:
        return '<p class="note">(no figure: this stage produced no result)</p>'
    from synergysim.report.figures import figure_png

    data = base64.b64encode(figure_png(figure, dpi=dpi)).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def _chart(kind: str, data, key: str | None = None) -> str:
    """A figure the page's script draws (:mod:`synergysim.report.charts`) when its data exist."""
    if data is None:
        return '<p class="note">(no figure: this stage produced no result)</p>'
    attribute = "" if key is None else f' data-key="{html.escape(key, quote=True)}"'
    return f'<div class="chart" data-chart="{kind}"{attribute}></div>'


def _figure_files(out: Path, folder: str | None) -> str:
    """Links to the figure files (PNG/SVG, ``[report] figures`` or ``synergysim report --figures``)
    in ``OUT/figures`` (``folder`` a subfolder, or the study figures), when there are any."""
    from urllib.parse import quote

    where = out / "figures" if folder is None else out / "figures" / folder
    files = sorted(p for p in where.glob("*") if p.suffix in (".png", ".svg")) if where.is_dir() else []
    if not files:
        return ""
    links = ", ".join(f'<a href="{html.escape(quote(p.relative_to(out).as_posix()), quote=True)}">{html.escape(p.name)}</a>'
                      for p in files)
    return f'<details><summary>Figure files ({len(files)})</summary><p class="note">{links}</p></details>'


def _cells(column: pd.Series, float_format) -> list[str] | None:
    """A column's cells as pandas' ``to_html(float_format=..., na_rep="", escape=True)`` writes
    them (floats by ``float_format``, missing values empty, text HTML-escaped), or None for a
    dtype left to pandas."""
    kind = column.dtype.kind
    values = column.tolist()
    if kind == "f":
        return ["" if v != v else float_format(v) for v in values]  # v != v: NaN
    if kind in "iu":
        return [str(v) for v in values]
    if kind == "b":
        return ["True" if v else "False" for v in values]
    if kind == "O" or isinstance(column.dtype, pd.StringDtype):
        missing = column.isna().tolist()
        if any(type(v) is not (float if gap else str) and not (gap and v is None) for v, gap in zip(values, missing)):
            return None  # numbers, lists, pd.NA, ... in a text column: pandas' own printing
        # as pandas: NaN empty, None named in an object column, tabs and line ends as \t \r \n
        return ["None" if v is None else "" if gap else html.escape(v.translate(_CONTROLS), quote=False)
                for v, gap in zip(values, missing)]
    return None


_CONTROLS = str.maketrans({"\t": "\\t", "\n": "\\n", "\r": "\\r"})


def _html_table(frame: pd.DataFrame, float_format) -> str:
    """``frame.to_html(index=False, border=0, float_format=float_format, na_rep="", escape=True)``,
    the same text, written a column at a time (pandas formats cell by cell: 25 times as long for
    the thousands of cells of a study's tables); a column of another dtype is left to pandas."""
    columns = [_cells(frame[name], float_format) for name in frame.columns]
    if frame.columns.has_duplicates or any(c is None for c in columns) or not all(type(n) is str for n in frame.columns):
        return frame.to_html(index=False, border=0, float_format=float_format, na_rep="", escape=True)
    head = "".join(f"      <th>{html.escape(name, quote=False)}</th>\n" for name in frame.columns)
    rows = "".join("    <tr>\n" + "".join(f"      <td>{cell}</td>\n" for cell in row) + "    </tr>\n"
                   for row in zip(*columns))
    return ('<table class="dataframe">\n  <thead>\n    <tr style="text-align: right;">\n' + head
            + "    </tr>\n  </thead>\n  <tbody>\n" + rows + "  </tbody>\n</table>")


def _table(frame: pd.DataFrame | None, *, max_rows: int = 60, float_format="{:.3g}".format) -> str:
    if frame is None or frame.empty:
        return '<p class="note">(empty)</p>'
    shown = frame.head(max_rows)
    text = '<div class="scroll">' + _html_table(shown, float_format) + "</div>"
    if len(frame) > max_rows:
        text += f'<p class="note">first {max_rows} of {len(frame)} rows; the whole table is in the Parquet/CSV file.</p>'
    return text


def _solver_text(config: dict, comparison: pd.DataFrame) -> str:
    """The evolve solver, and for the GA which implementation ran (the comparison table's
    ``batched`` column: the vectorised GA of every run of a recording's trials, or pymoo's per run)."""
    solver = str(config.get("evolve", {}).get("solver", ""))
    if solver != "ga" or "batched" not in comparison or comparison.empty:
        return solver
    batched = comparison["batched"].astype(bool)
    if batched.all():
        return "ga (batched: every run of a recording's trials in one vectorised GA, each run its own seed)"
    return "ga (pymoo, one run at a time)" if not batched.any() else "ga (batched and pymoo runs)"


def _kv(pairs) -> str:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in pairs)
    return f'<table class="kv">{rows}</table>'


def _task(model: dict | None) -> tuple[str, str]:
    """(joint, a line saying its conventions) from provenance's model (the knee when unsaid)."""
    model = model or {}
    joint = str(model.get("joint") or "knee")
    angle = str(model.get("angle_positive") or "flexion")
    positive = str(model.get("positive") or "extension")
    return joint, f"{joint}: {angle} angle positive (degrees), {positive} torque positive (N·m)"


def _muscle_map(model: dict | None) -> str:
    """The model and which EMG channels drive each of its muscles (mean of the channels listed)."""
    if not model:
        return ""
    rows = [{"model muscle": muscle, "channels": ", ".join(rule.get("channels", [])), "rule": rule.get("origin", "")}
            for muscle, rule in model.get("muscle_map", {}).items()]
    joint, _ = _task(model)
    return (f'<p>Model <code>{html.escape(str(model.get("source", "")))}</code>, {html.escape(joint)} coordinate '
            f'<code>{html.escape(str(model.get("knee_coordinate", "")))}</code>. Each driven muscle\'s activation is '
            'the mean of its channels; every other muscle of the model is passive.</p>'
            f'<details><summary>Channels driving the model\'s muscles</summary>{_table(pd.DataFrame(rows), max_rows=500)}</details>')


def _calibration_section(out: Path, tables: dict, extras: dict, config: dict) -> str:
    """Which model gave the torques (calibrated per subject, normative or generic), the measured
    torque's flags, the fit and cross-validation beside the uncalibrated model, the parameters."""
    empty = pd.DataFrame()
    trials = tables.get("trials", empty)
    info = extras.get("calibration")
    title = NORMATIVE_TITLE if (info or {}).get("mode") == "normative" else dict(SECTIONS)["calibration"]
    parts = [f'<h2 id="calibration">{html.escape(title)}</h2>']
    flagged = trials[trials["torque_flags"].fillna("").astype(str) != ""] if "torque_flags" in trials else empty
    if "measured_torque_unit" in trials and (trials["measured_torque_unit"] == "unscaled").any():
        parts.append('<p class="bad">The torque channel of some recordings has no unit: its values are kept in the '
                     "file's units, never shown as N·m, and not used (give <code>[reading] torque_nm_per_unit</code>, "
                     "<code>--torque-scale</code>).</p>")
    if not info:
        has = "measured_torque_nm" in trials and trials["measured_torque_nm"].notna().any()
        why = ("calibration is off ([calibration] enabled = \"off\")" if has else
               "the study has no dynamometer torque in N·m")
        parts.append(f'<p>Model: <b>generic</b> (uncalibrated gait2392 parameters) for every subject; {html.escape(why)}.</p>')
        if not flagged.empty:
            parts.append("<h3>Flagged torque channels</h3>" + _table(
                flagged[["recording", "trial", "torque_flags"]], max_rows=500))
        return "".join(parts)
    mode = info.get("mode")
    fit = tables.get("calibration_fit", empty)
    if mode == "normative":
        parts.append("<p>Model: <b>normative</b>. No dynamometer torque was used: each subject's quadriceps (strength, "
                     "optimal fibre and tendon slack length scales) were fitted so that the model's maximal knee-extension "
                     "torque meets the normative per-kg values of Šarabon et al. (2021) at 15, 60 and 90 deg of flexion "
                     "(the middle of each 95 % confidence interval, times the body mass). A documented choice "
                     "(<code>[calibration] normative = true</code>), not the default.</p>")
    else:
        parts.append("<p>Model: <b>calibrated to the dynamometer</b>, per subject: of the strength scales per muscle "
                     "group, the optimal fibre and tendon slack length scales, the EMG gains and the shape factor A "
                     "(Lloyd &amp; Besier 2003), the set the subject's trials can support (below, per subject: the set "
                     "fitted and why), fitted with scipy's bounded least squares on the fast evaluator within "
                     "published bounds, then re-checked with OpenSim (the fit below is OpenSim's). Each parameter's "
                     "95 % interval is from the fit's curvature; it is identified when that interval is within "
                     "±10 % of its value, it is off its bounds and it trades off with no other parameter. Each "
                     "calibrated subject's torques and searches use its calibrated model and activations. "
                     f"{html.escape(str(info.get('method', '')))}</p>")
    for subject, reason in sorted(info.get("failures", {}).items()):
        parts.append(f'<p class="bad">Subject {html.escape(str(subject))} not calibrated (generic model): '
                     f"{html.escape(str(reason))}</p>")
    from synergysim.report.calibration_section import calibration_subjects
    from synergysim.report.figures import calibration_figure, task_labels

    parts.append(_figure(out, "calibration", "measured vs predicted torque",
                         lambda: calibration_figure(tables.get("calibration_predictions"), tables.get("calibration_fit"),
                                                    labels=task_labels(config)),
                         dpi=int(config.get("report", {}).get("dpi", 80))))
    if len(fit):
        parts.append('<p class="note">Each panel: a subject\'s measured torque (plateau minus rest) against the '
                     "model's active torque (its torque at the trial's activations minus at rest in the same posture), "
                     "the calibrated leg's held-out predictions in red, its fit in blue, the uncalibrated model's in "
                     "grey.</p>" if mode != "normative" else
                     '<p class="note">A normative calibration is fitted to no trial of the study: below, each '
                     "subject's normative values beside the calibrated and the uncalibrated model.</p>")
    parts.append(calibration_subjects(tables, extras))
    if len(fit):
        shown = fit.drop(columns=["osim", "parameter_set_reason", "confounded", "notes"], errors="ignore")
        parts.append("<details><summary>The fit table (R², RMSE in N·m and % of the subject's peak measured torque, "
                     "bias = predicted - measured, of the calibrated fit, of the held-out predictions "
                     "(<code>cv_</code>) and of the uncalibrated model on the same trials (<code>generic_</code>))"
                     "</summary>" + _table(shown, max_rows=500) + "</details>")
    parameters = tables.get("calibration_parameters", empty)
    if len(parameters):
        parts.append("<details><summary>The parameters table (every column, as stored)</summary>"
                     + _table(parameters, max_rows=2000) + "</details>")
    if not flagged.empty:
        parts.append("<h3>Flagged torque channels</h3>" + _table(flagged[["recording", "trial", "torque_flags"]],
                                                                   max_rows=500))
    return "".join(parts)


def _warnings(recordings: pd.DataFrame) -> str:
    """What the readers kept, assumed or did for each recording (the recordings table's
    ``warnings``, one per line), so nothing accepted is silently ignored."""
    if "warnings" not in recordings:
        return ""
    rows = [(r, w) for r, text in zip(recordings["recording"], recordings["warnings"].fillna(""))
            for w in str(text).splitlines() if w]
    if not rows:
        return ""
    items = "".join(f"<li><code>{html.escape(str(r))}</code>: {html.escape(w)}</li>" for r, w in rows)
    return f'<p class="bad">Warnings ({len(rows)}), from reading the recordings:</p><ul>{items}</ul>'


#: How the report names where a recording's trials came from (``localised_from``).
TRIAL_SOURCES = {"emg": "the EMG (the paper's localisation)", "events": "start/end event pairs",
                 "torque": "the torque channel's plateaus above its rest baseline",
                 "force": "the force channel's plateaus above its rest baseline"}


def _trial_sources(recordings: pd.DataFrame) -> str:
    """Which recordings took their trials from events or the torque/force (no rest in the EMG)."""
    if "localised_from" not in recordings:
        return ""
    other = recordings[recordings["localised_from"].fillna("emg") != "emg"]
    if other.empty:
        return '<p class="note">Every recording\'s trials were localised from its EMG.</p>'
    items = "".join(f"<li><code>{html.escape(str(r))}</code>: {html.escape(TRIAL_SOURCES.get(s, str(s)))}</li>"
                    for r, s in zip(other["recording"], other["localised_from"]))
    return (f"<p>{len(other)} recording(s) have no rest in the EMG to tell contractions apart; their trials come "
            f"from:</p><ul>{items}</ul>")


def _clipping(clipping: pd.DataFrame, extras: dict, config: dict) -> str:
    """The activations' method in words, how many were clipped per muscle (ratios to the reference
    above 1, :func:`synergysim.emg.clipping_summary`) and the activation notes."""
    parts = []
    if extras.get("activation_methods"):
        parts.append(f'<p>{html.escape(extras["activation_methods"])}</p>')
    clip = config.get("activations", {}).get("clip", True)
    if clipping is not None and not clipping.empty and "n_clipped" in clipping:
        clipped, total = int(clipping["n_clipped"].sum()), int(clipping["n"].sum())
        if clip:
            muscles = ", ".join(f"{r.muscle} {int(r.n_clipped)} of {int(r.n)}" for r in clipping.itertuples()
                                if r.n_clipped)
            text = (f"{clipped} of {total} activations had a ratio to the reference above 1 and were clipped to 1"
                    + (f" ({muscles})" if muscles else "") + ". <code>[activations] clip = false</code> rescales "
                    "instead.")
        else:
            text = ("No activation was clipped (<code>[activations] clip = false</code>): a subject whose largest "
                    "ratio to the reference exceeds 1 has all its activations divided by that ratio (the "
                    "activations table's <code>rescale</code>).")
        parts.append(f'<h3 id="clipping">Clipping</h3><p>{text}</p>'
                     + _table(clipping, max_rows=100))
    notes = extras.get("activation_notes") or []
    if notes:
        parts.append(f"<details><summary>Notes of the activation step ({len(notes)})</summary><ul>"
                     + "".join(f"<li>{html.escape(str(n))}</li>" for n in notes) + "</ul></details>")
    return "".join(parts)


def _stage_times(provenance: dict) -> str:
    """Each stage's wall time (``provenance.json``'s ``stage_seconds``) and the run's."""
    seconds = provenance.get("stage_seconds") or {}
    if not seconds:
        return ""
    rows = [(name, f"{value:.2f} s") for name, value in seconds.items()]
    if provenance.get("wall_time_s") is not None:
        rows.append(("whole run (before writing the outputs)", f"{float(provenance['wall_time_s']):.2f} s"))
    return "<h3>Wall time per stage</h3>" + _kv(rows)


def write_report(out) -> Path:
    """Write ``out/report.html`` from the stored results of a run; returns its path."""
    out = Path(out)
    tables = read_tables(out)
    provenance = read_document(out, "provenance")
    extras = read_document(out, "extras")
    config = provenance.get("config", {})
    empty = pd.DataFrame()
    get = lambda name: tables.get(name, empty)  # noqa: E731
    recordings, trials, failures = get("recordings"), get("trials"), get("failures")
    activations, torques, comparison = get("activations"), get("torques"), get("comparison")
    from synergysim.report import charts
    from synergysim.report.figure_data import read_localisation, read_npz
    from synergysim.report.figures import task_labels

    stored = sorted((out / "figures" / "localisation").glob("*.npz")) if (out / "figures" / "localisation").exists() else []
    spectrum_path = out / "figures" / "spectrum.npz"
    leg = read_document(out, "leg_geometry") or None if config.get("report", {}).get("leg_picture", True) else None
    figure_data = charts.chart_data(tables, spectrum=read_npz(spectrum_path) if spectrum_path.is_file() else None,
                                    localisation={path.stem.replace("__", "/"): read_localisation(path) for path in stored},
                                    labels=task_labels(config), config=config, leg=leg)
    body = []
    body.append("<h1>synergysim study report</h1>")
    body.append(f'<p class="note">Study <code>{html.escape(str(extras.get("study", provenance.get("study", ""))))}</code>, '
                f'run {html.escape(str(provenance.get("started", "")))} to {html.escape(str(provenance.get("finished", "")))} UTC, '
                f'synergysim {html.escape(str(provenance.get("synergysim", "")))}. After Feldotto et al. (2022), '
                '<i>Evaluating Muscle Synergies with EMG Data and Physics Simulation in the Neurorobotics Platform</i>.</p>')
    joint, task_line = _task(provenance.get("model"))
    titles = {"torques": f"{joint.capitalize()} torque per trial"}
    if (extras.get("calibration") or {}).get("mode") == "normative":
        titles["calibration"] = NORMATIVE_TITLE
    sections = [(key, titles.get(key, title)) for key, title in SECTIONS]
    if joint != "knee":
        sections = [(key, title) for key, title in sections if key != "leg"] + [("leg", "The model")]
    if "closed_loop_fit" in tables:  # the closed-loop section, after the synergies, only when the run has it
        from synergysim.report.closed_loop_section import SECTION as CLOSED_LOOP

        sections.insert([key for key, _ in sections].index("synergies") + 1, CLOSED_LOOP)
    body.append("<nav>" + "".join(f'<a href="#{key}">{html.escape(title)}</a>' for key, title in sections) + "</nav>")

    # the study at a glance
    status = ('<span class="ok">every recording analysed</span>' if failures.empty else
              f'<span class="bad">{len(failures)} failure(s): see <a href="#failures">Failures</a></span>')
    glance = [
        ("recordings analysed", len(recordings)),
        ("subjects", ", ".join(map(str, sorted(recordings["subject"].dropna().unique()))) if "subject" in recordings else ""),
        ("task", task_line),
        (f"{joint} angles (deg)", ", ".join(f"{a:g}" for a in sorted(recordings["knee_angle_deg"].dropna().unique())) if "knee_angle_deg" in recordings else ""),
        ("positions", ", ".join(map(str, sorted(recordings["position"].dropna().unique()))) if "position" in recordings else ""),
        ("trials found", len(trials)),
        ("activation method", config.get("activations", {}).get("method", "")),
        ("cut-off frequency (Hz)", "" if extras.get("cutoff_hz") is None else f"{extras['cutoff_hz']:.1f}"),
        ("torque method", config.get("torque", {}).get("method", "")),
        ("evolve solver", _solver_text(config, comparison)),
        ("execution", json.dumps(provenance.get("execution", {}))),
        ("wall time (s)", provenance.get("wall_time_s", "")),
    ]
    body.append(f'<h2 id="glance">The study at a glance</h2><p>{status}</p>{_kv(glance)}')
    if extras.get("notes"):
        body.append("<p>Notes:</p><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in extras["notes"]) + "</ul>")
    body.append(_warnings(recordings))
    if not recordings.empty:
        body.append("<details><summary>Recordings</summary>" + _table(recordings.drop(columns=["sha256"], errors="ignore"), max_rows=500) + "</details>")

    # trial localisation
    body.append('<h2 id="trials">Trial localisation</h2><p>Summed activity spectrogram, activity curve with the '
                'SNR threshold, and the EMG with each trial\'s span and centre (the paper\'s Fig. 5).</p>')
    inline = int(config.get("report", {}).get("localisation_figures", 4))
    if stored:
        body.append('<p class="note">Drag across a panel to zoom in on a stretch of the recording (its three panels '
                    'follow), double-click to zoom out; the legend gives the values under the cursor.</p>')
    for index, name in enumerate(figure_data["localisation"]):
        chart = _chart("localisation", figure_data["localisation"][name], name)
        if index < inline:
            body.append(f"<h3>{html.escape(name)}</h3>{chart}")
        else:  # drawn when opened, so a large study's page opens fast
            body.append(f"<details><summary>{html.escape(name)}</summary>{chart}</details>")
    body.append(_figure_files(out, "localisation"))
    body.append(_trial_sources(recordings))
    if trials is not None and not trials.empty:
        body.append("<details><summary>All trials found</summary>" + _table(trials, max_rows=2000) + "</details>")

    body.append(f'<h2 id="spectrum">Spectrum and cut-off</h2>{_chart("spectrum", figure_data["spectrum"])}')
    if not activations.empty:
        summary = (activations.groupby(["subject", "knee_angle_deg", "muscle"], sort=True)["activation"]
                   .agg(["mean", "std", "count"]).reset_index())
    else:
        summary = empty
    body.append('<h2 id="activations">Activations per muscle, angle and subject</h2>'
                '<p>Each subject\'s mean activation over its trials at each angle (± sd in the legend).</p>'
                f'{_chart("activations", figure_data["activations"])}'
                f'<details><summary>Mean activation per subject, angle and muscle</summary>{_table(summary, max_rows=1000)}</details>'
                + _clipping(get("clipping"), extras, config))
    body.append('<h2 id="correlations">Muscle-angle correlations</h2><p>Pearson correlation of each muscle\'s activation '
                'with knee angle, per subject and pooled (the paper\'s Fig. 8: quadriceps negative).</p>'
                f'{_chart("correlations", figure_data["correlations"])}{_table(get("correlations"))}')
    flagged = get("submaximal")
    if "submaximal" in flagged:
        flagged = flagged[flagged["submaximal"].astype(bool)]
    body.append(f'<h2 id="torques">{html.escape(joint.capitalize())} torque per trial</h2><p>The {html.escape(task_line)}; '
                'the model\'s active torque of each trial\'s activations (<code>active_torque_nm</code>: its torque minus '
                'the model\'s at rest in the same posture, like a dynamometer\'s plateau minus rest), the measured '
                'torque as black dots when the study has one; trials well below the subject\'s others at the same angle '
                'are flagged sub-maximal (red; the paper\'s Fig. 9). Hover a trial for its values.</p>'
                f'{_chart("torques", figure_data["torques"])}<h3>Flagged sub-maximal trials</h3>{_table(flagged)}'
                f'<details><summary>All torques</summary>{_table(torques, max_rows=2000)}</details>')
    body.append(_calibration_section(out, tables, extras, config))
    similarity = charts.similarity_table(comparison)
    body.append('<h2 id="evolved">Natural vs evolved patterns</h2><p>Patterns found by the solver that produce each '
                f'trial\'s {html.escape(joint)} torque, beside the EMG-derived one (the paper\'s Figs. 10-11).</p>'
                f'{_chart("natural_vs_evolved", figure_data["natural_vs_evolved"])}'
                '<p>Mean similarity of the natural and evolved patterns per subject and angle (the table below).</p>'
                f'{_chart("similarity", figure_data["similarity"])}'
                f'{_table(similarity)}')
    body.append(f'<h2 id="synergies">Synergies and VAF</h2>{_chart("synergies", figure_data["synergies"])}'
                f'<details><summary>Synergy weights</summary>{_table(get("synergies"), max_rows=500)}</details>')
    if "closed_loop_fit" in tables:  # the [closed_loop] stage's section, only when the run has it
        from synergysim.report.closed_loop_section import closed_loop_section
        body.append(closed_loop_section(out, tables, config, dpi=int(config.get("report", {}).get("dpi", 80))))
    # the leg picture (another joint: the segment picture) of the strongest trial, drawn by the page
    heading, picture = ("The leg", "leg picture") if joint == "knee" else ("The model", "segment picture")
    body.append(f'<h2 id="leg">{heading}</h2>{_chart("leg", figure_data["leg"], picture)}'
                + _muscle_map(provenance.get("model")))
    body.append('<h2 id="failures">Failures</h2>' + (
        '<p class="ok">None: every recording was read and analysed.</p>' if failures.empty else _table(failures, max_rows=1000)))
    versions = provenance.get("versions", {})
    run_facts = [(key, provenance.get(key, "")) for key in ("started", "finished", "python", "platform")]
    body.append('<h2 id="provenance">Provenance</h2>' + _stage_times(provenance)
                + _kv(run_facts + [(k, v) for k, v in versions.items()])
                + "<details><summary>Configuration</summary><pre>" + html.escape(json.dumps(config, indent=2)) + "</pre></details>"
                + "<details><summary>Input files (sha256)</summary>"
                + _table(pd.DataFrame(sorted(provenance.get("inputs", {}).get("files", {}).items()), columns=["file", "sha256"]), max_rows=5000)
                + "</details>")
    body.append(_figure_files(out, None))
    style, script = charts.chart_script()
    body.append(f'<script type="application/json" id="synergysim-figure-data">{charts.page_json(figure_data)}</script>'
                f"<script>{script}</script>")
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<link rel=\"icon\" href=\"data:,\"><meta name=\"viewport\" content=\"width=device-width,initial-scale=1\">"
            f"<title>synergysim report</title><style>{style}{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
    return atomic_write_text(out / "report.html", page)
