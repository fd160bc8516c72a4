"""The report's calibration section: which leg gave each subject's torques and what its numbers mean.

Drawn from the run's stored calibration tables (``calibration_fit``, ``calibration_parameters``,
``calibration_predictions``; :mod:`synergysim.study.calibration`) and ``extras.json``'s
``calibration`` (each subject's notes and confounded sets with the combination the torques fix);
nothing is fitted again. Per subject it says, as text, the parameter set fitted and why, the fit,
the cross-validation (leave-one-angle-out R² and RMSE by default) beside the uncalibrated model,
the notes of the fit (a parameter on a bound and why, trials left out), and a table of the
parameters: value, 95 % interval, and what the torques say of it (identified, on a bound, trading
off with another parameter and the combination of them that is fixed), each strength labelled with
what it is relative to (the study's EMG normalisation). A normative calibration shows the
normative values it was fitted to beside the calibrated and uncalibrated model.

Conventions: torques in N·m positive in the task's direction (the knee's extension), scales
dimensionless (1 = the generic model), the shape factor A of Lloyd & Besier (2003) in [-3, 0].
"""

from __future__ import annotations

import html
import math

import pandas as pd

#: What each kind of parameter is, in words (the parameters table's ``kind``).
KIND_LABELS = {
    "strength": "strength (maximal isometric force scale)",
    "optimal_fiber_length": "optimal fibre length scale",
    "tendon_slack_length": "tendon slack length scale",
    "emg_gain": "EMG gain",
    "shape_factor": "shape factor A (Lloyd & Besier 2003)",
}
#: How the report names a cross-validation scheme (the fit table's ``cv``).
CV_LABELS = {
    "leave-one-angle-out": "Leave-one-angle-out (each angle's trials predicted by a calibration fitted without them)",
    "leave-one-trial-out": "Leave-one-trial-out (each trial predicted by a calibration fitted without it)",
}


def _number(value, digits: int = 3) -> str:
    """A parameter value as the page prints it (fixed ``digits`` decimals), or an em dash."""
    return "—" if not _finite(value) else f"{float(value):.{digits}f}"


def _finite(value) -> bool:
    try:
        return value is not None and math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


def _flag(value) -> bool:
    """A boolean column's cell (True/False, or a string from a CSV)."""
    if isinstance(value, str):
        return value.strip().lower() == "true"
    return bool(value) if value is not None and not (isinstance(value, float) and math.isnan(value)) else False


def _text(value) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)


def parameter_label(row: dict) -> str:
    """``strength:quadriceps`` as a reader says it: ``quadriceps strength (maximal isometric force
    scale)``; ``emg_gain:VL`` as ``VL EMG gain``."""
    name, kind = _text(row.get("name")), _text(row.get("kind"))
    what = KIND_LABELS.get(kind, kind or name)
    _, _, target = name.partition(":")
    return f"{target} {what}" if target else what


def _combination_text(entry: dict) -> str:
    """A confounded set's combination the torques fix, ``a × b^c = v (95 % lo–hi)``, and whether it
    is identified (its interval's half-width within the identified bar of its value)."""
    from synergysim.calibration.fit import IDENTIFIED_HALF_WIDTH

    combination = entry.get("combination")
    members = list(entry.get("parameters") or [])
    if not combination or not members:
        return "the torques fix a combination of them, not each"
    exponents = combination.get("exponents") or [1.0] * len(members)
    product = " × ".join([members[0]] + [f"{m}^{e:.2f}" for m, e in zip(members[1:], exponents[1:])])
    value = float(combination["value"])
    low, high = (float(v) for v in combination["ci95"])
    narrow = value > 0 and (high - low) / 2 <= IDENTIFIED_HALF_WIDTH * value
    said = f"{product} = {value:.3g} (95 % {low:.3g}–{high:.3g})"
    return (f"their combination is identified: {said}" if narrow else
            f"their combination {said} is not narrow enough to be called identified either")


def parameter_status(row: dict, confounded: list[dict], notes=()) -> tuple[list[str], str]:
    """What the torques say of one parameter (a row of ``calibration_parameters``): the labels
    (``identified``, ``bound``, ``confounded``, ``not-identified``, ``no-interval``) and the text.
    ``confounded`` the subject's confounded sets (``extras.json``, with their combination);
    ``notes`` the notes of its fit shown beside the table (a bound's why)."""
    from synergysim.calibration.fit import IDENTIFIED_HALF_WIDTH

    labels, parts = [], []
    name = _text(row.get("name"))
    low, high, value = row.get("ci95_low"), row.get("ci95_high"), row.get("value")
    interval = _finite(low) and _finite(high)
    scale = ("its bound width" if row.get("kind") == "shape_factor" else "the value")
    if _flag(row.get("identified")):
        labels.append("identified")
        reference = (float(row["high"]) - float(row["low"]) if row.get("kind") == "shape_factor" and
                     _finite(row.get("high")) and _finite(row.get("low")) else abs(float(value)))
        share = (float(high) - float(low)) / 2 / reference * 100 if interval and reference > 0 else float("nan")
        parts.append(f"identified: the 95 % interval is ±{share:.1f} % of {scale}" if math.isfinite(share)
                     else "identified")
    at = _text(row.get("at_bound"))
    if _flag(row.get("bound_hit")) or at:
        labels.append("bound")
        bound = row.get("low") if at == "low" else row.get("high") if at == "high" else None
        where = f"its {at} bound" if at else "a bound"
        why = any(name in str(note) and "bound" in str(note) for note in notes)
        parts.append(f"on {where}" + (f" ({float(bound):g}; {_text(row.get('source'))})" if _finite(bound) else "")
                     + ": not identified (the fit would move it beyond the bound" + ("; see the notes above)" if why else ")"))
    partners = [p for p in _text(row.get("confounded_with")).split(",") if p]
    if partners:
        labels.append("confounded")
        sets = [entry for entry in confounded if name in (entry.get("parameters") or [])]
        text = f"trades off with {', '.join(partners)}"
        if sets:
            text += " (" + "; ".join(_combination_text(entry) for entry in sets) + ")"
        parts.append(text)
    if "ci95_low" not in row:  # a folder written before the calibration gave intervals
        labels.append("no-interval")
        parts.append("no interval stored (the run that wrote this folder gave none)")
    elif not interval:
        labels.append("no-interval")
        parts.append("no interval: the trials leave no residual degrees of freedom, so nothing is called identified")
    elif not labels:
        labels.append("not-identified")
        parts.append(f"not identified: its 95 % interval is wider than ±{IDENTIFIED_HALF_WIDTH * 100:g} % of {scale}")
    return labels, "; ".join(parts)


def _parameter_table(rows: list[dict], confounded: list[dict], subject: str, notes=()) -> str:
    head = ("<tr><th>parameter</th><th>acts on</th><th>value</th><th>95 % interval</th><th>generic</th>"
            "<th>bounds</th><th>what the torques say</th></tr>")
    body = []
    for row in rows:
        labels, status = parameter_status(row, confounded, notes)
        name = _text(row.get("name"))
        relative = _text(row.get("relative_to"))
        label = f"{html.escape(parameter_label(row))}<br><code>{html.escape(name)}</code>"
        if relative:
            label += f'<br><span class="note relative-to">relative to {html.escape(relative)}</span>'
        low, high = row.get("ci95_low"), row.get("ci95_high")
        interval = (f"{_number(low)} – {_number(high)}" if _finite(low) and _finite(high) else "no interval")
        attributes = " ".join(f'data-{key}="{float(row[column])!r}"' for key, column in
                              (("value", "value"), ("ci95-low", "ci95_low"), ("ci95-high", "ci95_high"))
                              if _finite(row.get(column)))
        body.append(
            f'<tr data-parameter="{html.escape(name, quote=True)}" data-status="{" ".join(labels)}" {attributes}>'
            f"<td>{label}</td><td>{html.escape(_text(row.get('targets')).replace(',', ', '))}</td>"
            f'<td class="value">{_number(row.get("value"))}</td><td class="interval">{interval}</td>'
            f'<td class="num">{_number(row.get("generic"))}</td>'
            f'<td class="num">{_number(row.get("low"))} – {_number(row.get("high"))}</td>'
            f'<td class="status">{html.escape(status)}</td></tr>')
    return (f'<div class="scroll"><table class="calibration-parameters" data-subject="{html.escape(subject, quote=True)}">'
            f"{head}{''.join(body)}</table></div>")


def _metrics(prefix: str, row: dict) -> str:
    """``R² 0.99, RMSE 4.7 N·m (2.2 % of the peak), bias +0.3 N·m`` of the fit table's columns
    with ``prefix`` ("", ``cv_``, ``generic_``)."""
    r2, rmse, pct, bias = (row.get(f"{prefix}{k}") for k in ("r2", "rmse_nm", "rmse_pct", "bias_nm"))
    if not _finite(r2):
        return ""
    text = f'R² <span data-metric="{prefix}r2">{float(r2):.3f}</span>'
    if _finite(rmse):
        text += f', RMSE <span data-metric="{prefix}rmse_nm">{float(rmse):.2f}</span> N·m'
        if _finite(pct):
            text += f' (<span data-metric="{prefix}rmse_pct">{float(pct):.1f}</span> % of the peak)'
    if _finite(bias):
        text += f", bias {float(bias):+.2f} N·m"
    return text


def _fit_text(row: dict, normative: bool) -> str:
    """The subject's fit, its cross-validation and the uncalibrated model, in a paragraph."""
    n, peak = row.get("n_trials"), row.get("peak_nm")
    on = (f"the {int(n)} normative values" if normative else f"{int(n)} usable trials") if _finite(n) else "the trials"
    peak_text = f", the subject's peak {float(peak):.0f} N·m" if _finite(peak) and not normative else ""
    parts = [f"Fit on {on} (OpenSim's torques{peak_text}): {_metrics('', row) or 'no metrics'}."]
    scheme = _text(row.get("cv"))
    cv = _metrics("cv_", row)
    if cv:
        parts.append(f"{CV_LABELS.get(scheme, html.escape(scheme))}: {cv}.")
    elif not normative:
        parts.append("No cross-validation ([calibration] cv = \"none\")." if scheme in ("", "none") else
                     f"No {html.escape(scheme)} cross-validation (see the notes).")
    generic = _metrics("generic_", row)
    if generic:
        parts.append(f"Uncalibrated model on the same {'values' if normative else 'trials'}: {generic}.")
    return f'<p class="calibration-fit">{" ".join(parts)}</p>'


def _normative_table(predictions: pd.DataFrame, subject: str) -> str:
    """The normative values a subject's curve was fitted to beside its calibrated and generic model."""
    if predictions is None or "fold" not in predictions:
        return ""
    part = predictions[(predictions["fold"] == "normative") & (predictions["subject"].astype(str) == subject)]
    if part.empty:
        return ""
    rows = "".join(f"<tr><td>{float(r.knee_angle_deg):g}</td><td>{float(r.measured_nm):.1f}</td>"
                   f"<td>{float(r.predicted_nm):.1f}</td><td>{float(r.generic_nm):.1f}</td></tr>"
                   for r in part.sort_values("knee_angle_deg").itertuples())
    return ('<table class="normative-values"><tr><th>knee flexion (deg)</th><th>normative maximal extension torque '
            "(N·m)</th><th>calibrated model's active torque (N·m)</th><th>uncalibrated model's (N·m)</th></tr>"
            f"{rows}</table>")


def subject_calibration(subject: str, fit_row: dict, parameters: list[dict], entry: dict,
                        predictions: pd.DataFrame | None, *, normative: bool) -> str:
    """One subject's part of the section: the set fitted and why, the fit and cross-validation, the
    notes, the parameter table. ``entry`` the subject's ``extras.json`` calibration (notes,
    confounded sets), empty for an older folder."""
    confounded = list(entry.get("confounded") or [])
    parameter_set = _text(fit_row.get("parameter_set")) or _text(entry.get("parameter_set"))
    reason = _text(fit_row.get("parameter_set_reason")) or _text(entry.get("parameter_set_reason"))
    parts = [f'<h3 id="calibration-{html.escape(subject, quote=True)}">Subject {html.escape(subject)}: '
             f"{html.escape(_text(fit_row.get('model')))}</h3>"]
    if parameter_set:
        parts.append(f'<p class="parameter-set">Parameter set fitted: <b>{html.escape(parameter_set)}</b>. '
                     f'Why: <span class="parameter-set-reason">{html.escape(reason)}</span></p>')
    parts.append(_fit_text(fit_row, normative))
    if normative:
        parts.append(_normative_table(predictions, subject))
    shown = {pair.get("text") for pair in confounded}  # the table says these
    notes = [n for n in entry.get("notes") or [] if n not in shown]
    if not confounded and _text(fit_row.get("confounded")):  # an older folder: the fit table's text
        notes += [t for t in _text(fit_row.get("confounded")).split("; ") if t]
    if notes:
        parts.append('<p>Notes of the fit:</p><ul class="calibration-notes">'
                     + "".join(f"<li>{html.escape(str(n))}</li>" for n in notes) + "</ul>")
    if parameters:
        relative = sorted({_text(r.get("relative_to")) for r in parameters if _text(r.get("relative_to"))})
        if relative:
            parts.append(f'<p class="relative-to">Strength scales are relative to {html.escape("; ".join(relative))}: '
                         "a scale of 1.2 is 20 % more torque per unit of normalised EMG than the generic model's, not a "
                         "muscle 20 % stronger.</p>")
        parts.append(_parameter_table(parameters, confounded, subject, notes))
    return "".join(parts)


def calibration_subjects(tables: dict, extras: dict) -> str:
    """Every calibrated subject's part (:func:`subject_calibration`), in the fit table's order."""
    fit = tables.get("calibration_fit")
    if fit is None or fit.empty:
        return ""
    parameters = tables.get("calibration_parameters", pd.DataFrame())
    info = extras.get("calibration") or {}
    subjects = info.get("subjects") or {}
    normative = info.get("mode") == "normative"
    parts = []
    for row in fit.to_dict(orient="records"):
        subject = str(row["subject"])
        rows = (parameters[parameters["subject"].astype(str) == subject].to_dict(orient="records")
                if "subject" in parameters else [])
        parts.append(subject_calibration(subject, row, rows, subjects.get(subject) or {},
                                         tables.get("calibration_predictions"), normative=normative))
    return "".join(parts)


__all__ = ["CV_LABELS", "KIND_LABELS", "calibration_subjects", "parameter_label", "parameter_status",
           "subject_calibration"]
