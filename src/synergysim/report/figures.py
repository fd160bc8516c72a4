"""Figures of a study run, drawn from its tables (matplotlib; each function returns a Figure).

Conventions: the task's angle in degrees and torque in N·m, positive in its direction (the knee:
flexion angle, 0 = straight, extension torque; the labels say which, :func:`task_labels`),
activations in [0, 1]. The figures mirror the results of Feldotto et al. (2022): muscle-angle
correlations (Fig. 8), knee torque per trial with sub-maximal trials (Fig. 9), natural vs evolved
patterns (Figs. 10-11).
"""

from __future__ import annotations

from synergysim.errors import InputError

import io
import logging
from collections.abc import Mapping

import numpy as np

from synergysim.recording import CANONICAL_MUSCLES


def _subplots(*args, figsize, layout="constrained", **kwargs):
    """A Figure and its axes, made without pyplot (no global registry, no GUI backend)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, layout=layout)
    return figure, figure.subplots(*args, **kwargs)


def figure_png(figure, *, dpi: int = 80, compress_level: int = 1) -> bytes:
    """The figure as PNG bytes; ``compress_level`` is zlib's (0-9): 1, the default, writes a figure
    several times faster than Pillow's default 6 for files about 5 % larger. A figure whose
    decorations leave its axes no room under the constrained layout (matplotlib would warn and
    draw it anyway) is drawn without that layout."""
    import warnings

    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="constrained_layout not applied", category=UserWarning)
        try:
            figure.savefig(buffer, format="png", dpi=dpi, pil_kwargs={"compress_level": compress_level})
            return buffer.getvalue()
        except UserWarning:
            figure.set_layout_engine("none")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, pil_kwargs={"compress_level": compress_level})
    return buffer.getvalue()


def short_label(text, width: int = 32) -> str:
    """``text`` for a legend or title, at most ``width`` characters: a longer one keeps its start
    and end around an ellipsis (a subject or recording named by a long path)."""
    text = str(text)
    return text if len(text) <= width else f"{text[:width // 2 - 1]}…{text[-(width - width // 2):]}"


#: The knee's axis labels (the paper's task).
KNEE_LABELS = {"joint": "knee", "angle": "knee flexion (deg)", "torque": "knee extension torque (N·m)",
               "Torque": "Knee torque", "agonists": "quadriceps", "positive": "extension"}


def task_labels(config: dict | None = None) -> dict:
    """Axis labels for the run's task (``[model] joint`` / ``task``): the joint, what a positive
    angle and a positive torque are (:mod:`synergysim.task`); the knee's by default."""
    from synergysim.task import make_task

    section = (config or {}).get("model") or {}
    joint, direction = section.get("joint") or "knee", section.get("task") or None
    if joint == "knee" and direction in (None, "extension"):
        return dict(KNEE_LABELS)
    try:
        task = make_task(joint, task=direction, channels=section.get("channels") or None)
    except InputError:  # an unusable [model] section was refused before the run; label plainly
        return {"joint": str(joint), "angle": f"{joint} angle (deg)", "torque": f"{joint} torque (N·m)",
                "Torque": f"{str(joint).capitalize()} torque", "agonists": "agonists", "positive": "the task's direction"}
    angle = f"{task.joint} {task.positive_angle}" if task.positive_angle != "coordinate" else f"{task.joint} angle"
    return {"joint": task.joint, "angle": f"{angle} (deg)", "torque": f"{task.joint} {task.positive} torque (N·m)",
            "Torque": f"{task.joint.capitalize()} torque", "agonists": "agonists", "positive": task.positive}


def _muscles(table) -> list[str]:
    present = list(dict.fromkeys(table["muscle"])) if "muscle" in table else []
    return [m for m in CANONICAL_MUSCLES if m in present] + [m for m in present if m not in CANONICAL_MUSCLES]


def activations_figure(activations, *, labels=KNEE_LABELS):
    """Activation of each muscle against knee angle, one line per subject (mean over trials)."""
    if not len(activations):
        return None
    muscles = _muscles(activations)
    columns = min(4, max(1, len(muscles)))
    rows = int(np.ceil(len(muscles) / columns))
    figure, axes = _subplots(rows, columns, figsize=(3.0 * columns, 2.4 * rows), sharex=True, sharey=True, squeeze=False)
    for axis, muscle in zip(axes.flat, muscles):
        part = activations[activations["muscle"] == muscle]
        for subject, by_subject in part.groupby("subject", sort=True):
            means = by_subject.groupby("knee_angle_deg")["activation"].agg(["mean", "std"]).sort_index()
            axis.errorbar(means.index, means["mean"], yerr=means["std"].fillna(0), marker="o", ms=3, capsize=2, label=short_label(subject))
        axis.set_title(muscle)
        axis.set_ylim(0, 1.05)
        axis.grid(alpha=0.3)
    spare = list(axes.flat[len(muscles):])
    for axis in spare:
        axis.set_axis_off()
    for axis in axes[-1]:
        axis.set_xlabel(labels["angle"])
    for axis in axes[:, 0]:
        axis.set_ylabel("activation")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        (spare[0] if spare else axes.flat[0]).legend(handles, labels, loc="center", title="subject", fontsize=7)
    figure.suptitle("Activations per muscle, angle and subject (mean ± sd over trials)")
    return figure


def correlations_figure(correlations, *, labels=KNEE_LABELS):
    """Pearson r of each muscle's activation with knee angle, per subject and pooled (paper's Fig. 8)."""
    if not len(correlations):
        return None
    figure, axis = _subplots(figsize=(7, 3.2))
    if len(correlations):
        muscles = _muscles(correlations)
        subjects = list(dict.fromkeys(correlations["subject"].astype(str)))
        width = 0.8 / max(1, len(subjects))
        x = np.arange(len(muscles))
        for index, subject in enumerate(subjects):
            part = correlations[correlations["subject"].astype(str) == subject].set_index("muscle")
            values = [float(part["r"].get(m, np.nan)) for m in muscles]
            axis.bar(x + (index - (len(subjects) - 1) / 2) * width, values, width,
                     label=short_label(subject), color="0.2" if subject == "pooled" else None)
        axis.set_xticks(x, muscles)
        axis.legend(fontsize=7, ncol=min(6, len(subjects)))
    axis.axhline(0, color="k", lw=0.8)
    axis.set_ylim(-1, 1)
    axis.set_ylabel(f"Pearson r with {labels['joint']} angle")
    axis.set_title("Muscle-angle correlations")
    axis.grid(axis="y", alpha=0.3)
    return figure


def torque_column(torques) -> str:
    """The model's torque a figure shows: ``active_torque_nm`` (the trial's torque minus the
    model's at rest in the same posture, like a dynamometer's plateau minus rest; issue 18), or
    ``muscle_torque_nm`` in the tables of a run made before the torques table had it."""
    return "active_torque_nm" if "active_torque_nm" in torques else "muscle_torque_nm"


def torques_figure(torques, submaximal=None, *, labels=KNEE_LABELS):
    """The model's active torque of every trial (:func:`torque_column`), per subject and angle,
    sub-maximal trials marked (paper's Fig. 9), the measured torque (plateau minus rest) as black
    dots beside it when the study has one."""
    if not len(torques):
        return None
    method = torques["method"].iloc[0] if len(torques) else "static"
    data = torques[torques["method"] == method] if len(torques) else torques
    subjects = sorted(data["subject"].astype(str).unique()) if len(data) else []
    flagged = set()
    if submaximal is not None and len(submaximal) and "submaximal" in submaximal:
        for row in submaximal[submaximal["submaximal"].astype(bool)].itertuples():
            flagged.add((row.recording, int(row.trial)))
    figure, axes = _subplots(1, max(1, len(subjects)), figsize=(3.6 * max(1, len(subjects)), 3.0), sharey=True, squeeze=False)
    for axis, subject in zip(axes[0], subjects):
        part = data[data["subject"].astype(str) == subject]
        angles = sorted(part["knee_angle_deg"].unique())
        for position, angle in enumerate(angles):
            trials = part[part["knee_angle_deg"] == angle].sort_values("trial")
            n = len(trials)
            xs = position + (np.arange(n) - (n - 1) / 2) * (0.8 / max(n, 1))
            colours = ["tab:red" if (r, int(t)) in flagged else "tab:blue" for r, t in zip(trials["recording"], trials["trial"])]
            axis.bar(xs, trials[torque_column(trials)], width=0.8 / max(n, 1) * 0.9, color=colours)
            if "measured_torque_nm" in trials and trials["measured_torque_nm"].notna().any():
                axis.plot(xs, trials["measured_torque_nm"], "o", color="k", ms=3)
        axis.set_xticks(range(len(angles)), [f"{a:g}°" for a in angles])
        axis.set_title(f"subject {subject}")
        axis.set_xlabel(f"{labels['angle'].removesuffix(' (deg)')}; trials left to right")
        axis.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel(labels["torque"])
    measured = "measured_torque_nm" in data and data["measured_torque_nm"].notna().any()
    figure.suptitle(f"{labels['Torque']} per trial ({method}, the model's active torque"
                    f"{'; dots: measured' if measured else ''}); red = flagged sub-maximal")
    return figure


def natural_vs_evolved_figure(evolved, comparison, *, max_panels: int = 4, labels=KNEE_LABELS):
    """Natural vs evolved activation per muscle for a few trials, with the torque each gives (Figs. 10-11)."""
    if not len(evolved) or not len(comparison):
        return None
    first_run = evolved[evolved["run"] == evolved["run"].min()] if len(evolved) else evolved
    keys = list(dict.fromkeys(zip(first_run["recording"], first_run["trial"]))) if len(first_run) else []
    # one trial per angle of the first subject (as the paper shows one subject at an angle), then others
    chosen, seen_angles = [], set()
    for key in keys:
        angle = float(first_run[(first_run["recording"] == key[0])]["knee_angle_deg"].iloc[0])
        if angle not in seen_angles:
            chosen.append(key)
            seen_angles.add(angle)
        if len(chosen) == max_panels:
            break
    figure, axes = _subplots(1, max(1, len(chosen)), figsize=(3.4 * max(1, len(chosen)), 3.0), sharey=True, squeeze=False)
    for axis, (recording, trial) in zip(axes[0], chosen):
        part = first_run[(first_run["recording"] == recording) & (first_run["trial"] == trial)]
        muscles = _muscles(part)
        part = part.set_index("muscle").loc[muscles]
        x = np.arange(len(muscles))
        axis.bar(x - 0.2, part["natural"], 0.4, label="natural (EMG)")
        axis.bar(x + 0.2, part["evolved"], 0.4, label="evolved")
        row = comparison[(comparison["recording"] == recording) & (comparison["trial"] == trial)].iloc[0]
        axis.set_title(f"{row['subject']} {row['knee_angle_deg']:g}° trial {trial}\n"
                       f"{row['target_torque_nm']:.0f} vs {row['evolved_torque_nm']:.0f} N·m, cos {row['cosine_similarity']:.2f}",
                       fontsize=8)
        axis.set_xticks(x, muscles, fontsize=7)
        axis.set_ylim(0, 1.05)
    axes[0][0].set_ylabel("activation")
    axes[0][0].legend(fontsize=7)
    figure.suptitle(f"Natural vs evolved activation patterns (same {labels['joint']} torque)")
    return figure


def similarity_figure(comparison, *, labels=KNEE_LABELS):
    """Cosine similarity and Pearson r of natural vs evolved patterns against knee angle."""
    if not len(comparison):
        return None
    figure, axes = _subplots(1, 2, figsize=(7, 2.8), sharex=True)
    for axis, column, label in ((axes[0], "cosine_similarity", "cosine similarity"), (axes[1], "pearson_r", "Pearson r")):
        if len(comparison):
            for subject, part in comparison.groupby("subject", sort=True):
                axis.scatter(part["knee_angle_deg"], part[column], s=12, label=short_label(subject), alpha=0.8)
        axis.set_xlabel(labels["angle"])
        axis.set_ylabel(label)
        axis.set_ylim(-1.05, 1.05)
        axis.grid(alpha=0.3)
    if len(comparison):
        axes[0].legend(fontsize=7, title="subject")
    figure.suptitle("Similarity of natural and evolved patterns per trial")
    return figure


def synergies_figure(synergies, synergy_vaf=None, *, vaf_threshold: float | None = None):
    """Synergy weights (NMF) of the pooled activation table, and VAF against the number of synergies."""
    if not len(synergies):
        return None
    pooled = synergies[synergies["scope"] == "pooled"]
    n = int(pooled["synergy"].max()) if len(pooled) else 0
    figure, axes = _subplots(1, n + 1, figsize=(2.8 * n + 4.0, 3.0), squeeze=False, width_ratios=[1] * n + [1.4])
    for index in range(1, n + 1):
        part = pooled[pooled["synergy"] == index]
        axes[0][index - 1].bar(part["muscle"], part["weight"], color="tab:green")
        axes[0][index - 1].set_title(f"pooled synergy {index}")
        axes[0][index - 1].tick_params(axis="x", labelsize=7)
    if n:
        axes[0][0].set_ylabel("weight (unit norm)")
    axis = axes[0][n]
    vaf_axis(axis, synergy_vaf, vaf_threshold=vaf_threshold)
    figure.suptitle("Muscle synergies (NMF of the activation table, trials x muscles)")
    return figure


def vaf_axis(axis, synergy_vaf, *, vaf_threshold: float | None = None) -> None:
    """VAF against the number of synergies (integer ranks 1..the largest fitted), one line per
    scope (pooled in black), the chosen number ringed, and the threshold as a dashed line."""
    ranks, lowest = [1], 1.0
    if synergy_vaf is not None and len(synergy_vaf):
        for scope, part in synergy_vaf.groupby("scope", sort=False):
            part = part.sort_values("n_synergies")
            colour = "k" if scope == "pooled" else None
            line, = axis.plot(part["n_synergies"], part["vaf"], marker="o", ms=3, lw=1.2 if scope == "pooled" else 0.8,
                              label=str(scope), color=colour, zorder=3 if scope == "pooled" else 2)
            chosen = part[part["chosen"].astype(bool)]
            axis.plot(chosen["n_synergies"], chosen["vaf"], "o", ms=8, mfc="none", color=line.get_color(), zorder=4)
        ranks = sorted(int(r) for r in synergy_vaf["n_synergies"].unique())
        lowest = float(synergy_vaf["vaf"].min())
        axis.legend(fontsize=6, loc="lower right", title="ringed: chosen", title_fontsize=6)
    if vaf_threshold is not None:
        axis.axhline(vaf_threshold, color="tab:red", ls="--", lw=0.8)
        axis.annotate(f"{100 * vaf_threshold:g} % VAF", (0.02, vaf_threshold), xycoords=("axes fraction", "data"),
                      xytext=(0, 2), textcoords="offset points", fontsize=7, color="tab:red", va="bottom")
        lowest = min(lowest, vaf_threshold)
    top = max(ranks)
    axis.set_xticks(range(1, top + 1))
    axis.set_xlim(0.5, top + 0.5)
    axis.set_ylim(max(0.0, np.floor((lowest - 0.03) * 20) / 20), 1.005)
    axis.set_xlabel("number of synergies")
    axis.set_ylabel("VAF")
    axis.set_title("VAF")
    axis.grid(alpha=0.3)


def spectrum_figure(spectrum, cutoff_hz):
    """The spectrum averaged over all trials of the study, with the cut-off frequency (paper's Fig. 6)."""
    figure, axis = _subplots(figsize=(6, 2.8))
    if spectrum is not None:
        frequencies = np.asarray(spectrum["frequencies_hz"], float)
        amplitude = np.asarray(spectrum["amplitude"], float)
        axis.plot(frequencies, amplitude, lw=0.8)
        axis.set_xlim(0, min(frequencies.max(), 600))
    if cutoff_hz is not None and np.isfinite(cutoff_hz):
        axis.axvline(cutoff_hz, color="tab:red", ls="--", label=f"cut-off {cutoff_hz:.0f} Hz")
        axis.legend()
    axis.set_xlabel("frequency (Hz)")
    axis.set_ylabel("mean |FFT| (V)")
    axis.set_title("Spectrum averaged over all trials of the study")
    return figure


def calibration_figure(predictions, fit=None, *, labels=KNEE_LABELS):
    """Measured torque (plateau minus rest) against the model's active torque (its torque at the
    trial's activations minus at rest in the same posture; the ``calibration_predictions`` table's
    ``measured_nm`` and ``predicted_nm``, N·m, positive in the task's direction) per subject: the
    calibrated leg's cross-validated predictions (filled; or its fit when there is no
    cross-validation, open) and the uncalibrated generic model's (grey crosses), with the line of
    identity. The normative values a curve was fitted to (fold ``normative``) are not drawn."""
    if predictions is None or not len(predictions):
        return None
    data = predictions[predictions["fold"].isin(["fit", "cv"])]  # not the normative values a curve was fitted to
    if not len(data):
        return None
    subjects = sorted(data["subject"].astype(str).unique())
    metrics = {} if fit is None or not len(fit) else {str(r.subject): r for r in fit.itertuples()}
    positive = labels.get("positive", "extension")
    columns = min(len(subjects), 4)
    rows = int(np.ceil(len(subjects) / columns))
    figure, axes = _subplots(rows, columns, figsize=(3.4 * columns, 3.4 * rows), squeeze=False)
    for axis in axes.flat[len(subjects):]:
        axis.set_visible(False)
    for axis, subject in zip(axes.flat, subjects):
        part = data[data["subject"].astype(str) == subject]
        cv = part[part["fold"] == "cv"]
        fitted = part[part["fold"] == "fit"]
        shown = cv if len(cv) else fitted
        axis.scatter(fitted["measured_nm"], fitted["generic_nm"], marker="x", color="0.55", s=18, label="uncalibrated")
        if len(cv):
            axis.scatter(fitted["measured_nm"], fitted["predicted_nm"], facecolors="none", edgecolors="tab:blue", s=18,
                         label="calibrated (fit)")
        axis.scatter(shown["measured_nm"], shown["predicted_nm"], color="tab:red" if len(cv) else "tab:blue", s=18,
                     label="calibrated (held out)" if len(cv) else "calibrated (fit)")
        values = np.concatenate([part["measured_nm"], part["predicted_nm"], part["generic_nm"]]).astype(float)
        values = values[np.isfinite(values)]
        low, high = (float(values.min()), float(values.max())) if values.size else (0.0, 1.0)
        pad = 0.05 * (high - low or 1.0)
        axis.plot([low - pad, high + pad], [low - pad, high + pad], color="k", lw=0.8)
        row = metrics.get(subject)
        title = f"subject {short_label(subject)}"
        if row is not None:
            r2 = row.cv_r2 if len(cv) else row.r2
            title += f"\nR² {r2:.2f} ({'held out' if len(cv) else 'fit'}), uncalibrated {row.generic_r2:.2f}"
        axis.set_title(title, fontsize=9)
        axis.set_xlabel(f"measured torque, plateau − rest\n(N·m, {positive} positive)", fontsize=8)
        axis.set_ylabel(f"model's active torque\n(N·m, {positive} positive)", fontsize=8)
        axis.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    figure.suptitle(f"{labels.get('Torque', 'Knee torque')}: measured vs the model's active torque", fontsize=10)
    return figure


def figure_builders(tables: dict, extras: dict, *, config: dict) -> dict:
    """How to draw each figure of the report from the run's tables and ``extras`` (the cut-off,
    the stored leg document): name -> a function returning a matplotlib Figure or None."""
    labels = task_labels(config)
    builders = {
        "spectrum": lambda: _spectrum(extras),
        "activations": lambda: activations_figure(tables["activations"], labels=labels),
        "correlations": lambda: correlations_figure(tables["correlations"], labels=labels),
        "torques": lambda: torques_figure(tables["torques"], tables.get("submaximal"), labels=labels),
        "natural_vs_evolved": lambda: natural_vs_evolved_figure(tables["evolved"], tables["comparison"], labels=labels),
        "similarity": lambda: similarity_figure(tables["comparison"], labels=labels),
        "synergies": lambda: synergies_figure(tables["synergies"], tables.get("synergy_vaf"),
                                              vaf_threshold=config["synergies"].get("vaf_threshold")),
    }
    if "calibration_predictions" in tables:
        builders["calibration"] = lambda: calibration_figure(tables["calibration_predictions"], tables.get("calibration_fit"),
                                                             labels=labels)
    if config["report"]["leg_picture"]:  # the leg about the knee; another joint's two segments
        builders["leg"] = lambda: leg_figure(extras.get("leg"))
    if "closed_loop_fit" in tables:
        from synergysim.report.closed_loop_section import _figure_builders

        builders.update(_figure_builders(tables))
    return builders


def _draw(name, build):
    try:
        return build()
    except Exception as error:  # a figure that cannot be drawn leaves its section without it
        logging.getLogger("synergysim.study").warning("figure %s not drawn: %s: %s", name, type(error).__name__, error)
        return None


def study_figures(tables: dict, extras: dict, *, config: dict) -> dict:
    """Every figure of the report drawn from the run's tables and ``extras`` (the cut-off, the
    stored leg document), by name."""
    figures = {}
    for name, build in figure_builders(tables, extras, config=config).items():
        figure = _draw(name, build)
        if figure is not None:
            figures[name] = figure
    return figures


class LazyFigures(Mapping):
    """The report's figures (name -> matplotlib Figure), each drawn when it is first looked up
    (:func:`figure_builders`): a run whose figures are drawn by the reader's browser pays
    nothing for them. Iterating draws them all (a figure that draws as None is not listed)."""

    def __init__(self, builders: dict):
        self._builders, self._drawn = dict(builders), {}

    def _figure(self, name):
        if name not in self._drawn:
            self._drawn[name] = _draw(name, self._builders[name])
        return self._drawn[name]

    def __getitem__(self, name):
        if name not in self._builders or self._figure(name) is None:
            raise KeyError(name)
        return self._drawn[name]

    def __iter__(self):
        return iter([name for name in self._builders if self._figure(name) is not None])

    def __len__(self):
        return sum(1 for _ in self)


#: The file formats :func:`write_figures` writes (``[report] figures``, ``synergysim report --figures``).
FIGURE_FORMATS = ("png", "svg")


def figure_bytes(figure, fmt: str, *, dpi: int = 80) -> bytes:
    """The figure as ``fmt`` (``png``: :func:`figure_png`; ``svg``: text without fonts, so the file is small)."""
    if fmt == "png":
        return figure_png(figure, dpi=dpi)
    if fmt != "svg":
        raise ValueError(f"fmt must be one of {FIGURE_FORMATS}, got {fmt!r}")
    import matplotlib

    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "synergysim"}):  # the same figure, the same bytes
        figure.savefig(buffer, format="svg", dpi=dpi, metadata={"Date": None})
    return buffer.getvalue()


def stored_extras(out) -> dict:
    """What :func:`figure_builders` reads of ``extras``, from a run folder's files: ``extras.json``
    (the cut-off), ``figures/spectrum.npz`` (the averaged spectrum and the cut-off heuristic's
    histogram) and ``leg_geometry.json``."""
    from pathlib import Path
    from types import SimpleNamespace

    from synergysim.report.figure_data import read_npz
    from synergysim.report.results import read_document

    out = Path(out)
    extras = dict(read_document(out, "extras"))
    extras["leg"] = read_document(out, "leg_geometry") or None
    path = out / "figures" / "spectrum.npz"
    spectrum = read_npz(path) if path.is_file() else None
    if spectrum is not None and "bin_edges" in spectrum:
        extras["cutoff"] = SimpleNamespace(**spectrum)  # what plot_spectrum_cutoff reads of a CutoffResult
    elif spectrum is not None:
        extras["spectrum"] = {k: spectrum[k] for k in ("frequencies_hz", "amplitude") if k in spectrum} or None
        extras["cutoff_hz"] = None if not np.isfinite(spectrum["cutoff_hz"]) else float(spectrum["cutoff_hz"])
    return extras


def write_figures(out, fmt: str, *, dpi: int | None = None, tables: dict | None = None) -> set:
    """Draw every figure of a run folder with matplotlib into ``OUT/figures/<name>.<fmt>`` and each
    recording's localisation figure into ``OUT/figures/localisation/<recording>.<fmt>``, from what
    the run stored (its tables, ``extras.json``, ``figures/spectrum.npz``, ``leg_geometry.json``,
    ``figures/localisation/*.npz``); the figures of that format an earlier run left and this one
    did not draw are removed. ``dpi`` the configuration's ``[report] dpi`` unless given. Returns
    the paths written (an OSError when one cannot be written)."""
    from pathlib import Path

    from synergysim._atomic import atomic_write_bytes
    from synergysim.report.figure_data import read_localisation
    from synergysim.report.results import read_document, read_tables

    if fmt not in FIGURE_FORMATS:
        raise InputError("--figures", f"unknown figure format {fmt!r}; use one of {', '.join(FIGURE_FORMATS)}")
    out = Path(out)
    config = read_document(out, "provenance").get("config", {})
    dpi = int(config.get("report", {}).get("dpi", 80) if dpi is None else dpi)
    tables = read_tables(out) if tables is None else tables
    figures_dir = out / "figures"
    written = set()
    for name, build in figure_builders(tables, stored_extras(out), config=config).items():
        figure = _draw(name, build)
        if figure is not None:
            written.add(atomic_write_bytes(figures_dir / f"{name}.{fmt}", figure_bytes(figure, fmt, dpi=dpi)))
    kept = None
    for path in sorted((figures_dir / "localisation").glob("*.npz")):
        kept = trial_localisation_figure(read_localisation(path), figure=kept)
        written.add(atomic_write_bytes(path.with_suffix(f".{fmt}"), figure_bytes(kept, fmt, dpi=dpi)))
    for old in figures_dir.rglob(f"*.{fmt}"):
        if old not in written:
            old.unlink()
    return written


def _spectrum(extras):
    """The paper's Fig. 6 from the cut-off heuristic's result (the standard method has none)."""
    if extras.get("cutoff") is not None:
        from synergysim.emg.figures import plot_spectrum_cutoff

        return plot_spectrum_cutoff(extras["cutoff"])
    spectrum, cutoff = extras.get("spectrum"), extras.get("cutoff_hz")
    if spectrum is None and cutoff is None:
        return None
    return spectrum_figure(spectrum, cutoff)


def leg_figure(leg: dict | None):
    """The sagittal leg picture of the trial the run chose (the strongest), muscles coloured by
    activation (paper's Fig. 5), drawn from the document the run stored (``OUT/leg_geometry.json``:
    the trial, its counter torque and the model's geometry; :func:`synergysim.model.picture.draw_leg`)."""
    if not leg:
        return None
    from synergysim.model.picture import draw_leg

    return draw_leg(leg["geometry"], counter_torque_nm=leg["counter_torque_nm"],
                    title=f"subject {leg['subject']}, {leg['knee_angle_deg']:g}° trial {leg['trial']}: "
                          f"muscle torque {leg['muscle_torque_nm']:.0f} N·m (the strongest trial)")


def trial_localisation_figure(data: dict, *, figure=None):
    """The paper's Fig. 5 for one recording: summed activity spectrogram, activity curve with the
    threshold, and the EMG with each trial's span (shaded) and centre (cross), drawn from the
    recording's figure data (:func:`synergysim.report.figure_data.localisation_data`, or the
    ``OUT/figures/localisation/<recording>.npz`` a run stored).

    The EMG is drawn as the envelope the data keep (the minimum and maximum of each of 1200 runs
    of samples, two per pixel column of the 576-pixel-wide panel at the report's 80 dpi), so the
    drawing looks like every sample drawn, peaks included. ``figure``: a Figure an earlier call
    returned, drawn again for this recording (its data replaced, its axes kept: the same picture
    as a new Figure's), which saves making the Figure and its axes when one figure per recording
    is written.
    """
    if figure is None:
        figure = _localisation_frame()
    else:
        _clear_localisation_frame(figure)
    axes = figure.axes
    times, freqs = np.asarray(data["curve_times_s"]), np.asarray(data["frequencies_hz"])
    from synergysim.report.figure_data import spectrogram_db

    axes[0].imshow(spectrogram_db(data), origin="lower", aspect="auto", cmap="viridis",
                   extent=(times[0], times[-1], freqs[0], freqs[-1]), interpolation="nearest")
    axes[0].set_ylim(0, min(freqs.max(), 500))
    # titles at the top of their axes (y=1): the automatic placement only moves them off top ticks,
    # which these axes do not have, and costs a layout pass per draw
    axes[0].set_title("summed activity spectrogram (dB)", fontsize=9, y=1.0)
    axes[1].plot(times, data["curve"], lw=0.8)
    axes[1].axhline(float(data["threshold"]), color="tab:red", ls="--", lw=0.8, label="threshold")
    axes[1].set_title(f"activity curve (SNR {float(data['snr_db']):.0f} dB)", fontsize=9, y=1.0)
    axes[1].legend(fontsize=7, loc="upper right")
    muscles = [str(m) for m in data["muscles"]]
    for row, muscle in enumerate(muscles):
        axes[2].plot(data["times_s"], data["emg_mv"][row], lw=0.4, label=muscle)
    starts, ends, centres = (np.asarray(data[key], float) for key in ("start_s", "end_s", "centre_s"))
    for start, end in zip(starts, ends):
        for axis in axes[1:]:
            axis.axvspan(start, end, color="tab:orange", alpha=0.15)
    if len(centres):  # one line of crosses (not one line per trial)
        axes[2].plot(centres, np.zeros(len(centres)), ls="none", marker="x", color="k", ms=8, mew=2)
    axes[2].legend(fontsize=6, ncol=max(1, len(muscles)), loc="upper right")
    axes[2].set_title(f"EMG with the {len(centres)} trials found (spans shaded, centres x)", fontsize=9, y=1.0)
    return figure


def _localisation_frame():
    """The three axes of :func:`trial_localisation_figure`, labelled, without data."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 5.4), dpi=80, layout=None)  # the report's dpi: no change of dpi to save it
    axes = figure.subplots(3, 1, sharex=True)
    axes[0].set_ylabel("Hz")
    axes[1].set_ylabel("activity")
    axes[2].set_ylabel("EMG (mV)")
    axes[2].set_xlabel("time (s)")
    figure.subplots_adjust(left=0.08, right=0.98, top=0.95, bottom=0.08, hspace=0.45)
    figure._synergysim_localisation = True
    return figure


def _clear_localisation_frame(figure) -> None:
    """Remove the data of an earlier :func:`trial_localisation_figure` from ``figure`` (image,
    lines, spans, legends) and let its axes scale to the next data as a new figure's would."""
    if not getattr(figure, "_synergysim_localisation", False):
        raise ValueError("figure must be a Figure that trial_localisation_figure returned")
    for axis in figure.axes:
        for artist in [*axis.images, *axis.lines, *axis.patches]:
            artist.remove()
        if axis.get_legend() is not None:
            axis.get_legend().remove()
        axis.set_prop_cycle(None)  # the muscles' colours start again from the first
        axis.set_autoscale_on(True)
        axis.relim()
