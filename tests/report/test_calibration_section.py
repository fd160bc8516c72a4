"""The report's calibration section says what the calibration tables know: per subject the
parameter set fitted and why, the leave-one-angle-out fit, and each parameter's value, 95 %
interval and whether the torques identified it, put it on a bound or traded it off with another."""

from __future__ import annotations

import html
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from browser import check_page, find_chromium  # noqa: E402

FAST = {"evolve": {"solver": "static-opt"}, "report": {"dpi": 40}}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A 2 subjects x 4 angles x 3 trials synthetic study with dynamometer torque (hidden legs),
    run once calibrated to its torques and once to the normative values: {"dynamometer": out,
    "normative": out}."""
    from synergysim import run_study
    from synergysim.simulation import write_study

    root = tmp_path_factory.mktemp("calibration-report")
    write_study(root / "study", subjects=2, angles=(0, 30, 60, 90), trials=3, seed=11, rest_s=2.0, trial_s=1.5,
                with_torque=True)
    outs = {}
    for mode, extra in (("dynamometer", {}), ("normative", {"calibration": {"normative": True}})):
        result = run_study(root / "study", {**FAST, **extra}, out=root / mode, progress="none")
        assert result.exit_code == 0 and result.extras["calibration"]["mode"] == mode
        outs[mode] = root / mode
    return outs


VOID = {"br", "img", "hr", "meta", "link", "input", "col", "wbr"}


class _Section(HTMLParser):
    """The calibration section of a report: each parameter row's attributes and cells' text, the
    text of each subject's part (from its heading to the next), and where each text lies."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.inside = False
        self.rows: list[dict] = []
        self.subjects: dict[str, str] = {}
        self.paragraph_text: list[str] = []  # text outside tables
        self.subject = None
        self.stack: list[str] = []
        self.cells: list[str] | None = None
        self.metrics: dict[tuple[str, str], str] = {}
        self.metric = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "h2":
            self.inside = attrs.get("id") == "calibration"
        if not self.inside or tag in VOID:
            return
        self.stack.append(tag)
        if tag == "h3" and (attrs.get("id") or "").startswith("calibration-"):
            self.subject = attrs["id"][len("calibration-"):]
            self.subjects[self.subject] = ""
        if tag == "tr" and "data-parameter" in attrs:
            self.rows.append({"subject": self.subject, **attrs, "cells": []})
            self.cells = self.rows[-1]["cells"]
        if tag == "td" and self.cells is not None:
            self.cells.append("")
        if tag == "span" and "data-metric" in attrs:
            self.metric = attrs["data-metric"]
            self.metrics[(self.subject, self.metric)] = ""

    def handle_endtag(self, tag):
        if not self.inside or tag in VOID:
            return
        if self.stack:
            self.stack.pop()
        if tag == "tr":
            self.cells = None
        if tag == "span":
            self.metric = None

    def handle_data(self, data):
        if not self.inside:
            return
        if self.subject is not None:
            self.subjects[self.subject] += data
        if self.cells is not None and self.cells:
            self.cells[-1] += data
        elif "td" not in self.stack and "th" not in self.stack:
            self.paragraph_text.append(data)
        if self.metric is not None:
            self.metrics[(self.subject, self.metric)] += data


def _section(out: Path) -> _Section:
    parser = _Section()
    parser.feed((out / "report.html").read_text())
    return parser


def _confounded(out: Path) -> dict:
    import json

    return {s: e.get("confounded", []) for s, e in json.loads((out / "extras.json").read_text())["calibration"][
        "subjects"].items()}


def _check_rows(rows_shown: list[dict], parameters, confounded: dict) -> None:
    """Each shown parameter row against its row of the parameters table: the interval's numbers
    (to the digit in the attributes, to the page's 3 decimals in the text) and the labels."""
    shown = {(r["subject"], r["data-parameter"]): r for r in rows_shown}
    assert len(shown) == len(parameters) == len(rows_shown)
    for row in parameters.to_dict(orient="records"):
        page = shown[(row["subject"], row["name"])]
        label, _, value, interval, *_, status = page["cells"]
        assert float(page["data-value"]) == row["value"]
        assert float(page["data-ci95-low"]) == row["ci95_low"] and float(page["data-ci95-high"]) == row["ci95_high"]
        assert value == f"{row['value']:.3f}"
        assert interval == f"{row['ci95_low']:.3f} – {row['ci95_high']:.3f}"
        labels = page["data-status"].split()
        assert ("identified" in labels) == bool(row["identified"]) == status.startswith("identified")
        assert ("bound" in labels) == bool(row["bound_hit"]) == (f"on its {row['at_bound']} bound" in status)
        partners = [p for p in (row["confounded_with"] or "").split(",") if p]
        assert ("confounded" in labels) == bool(partners)
        if partners:
            assert f"trades off with {', '.join(partners)}" in status
            for entry in confounded[row["subject"]]:
                if row["name"] in entry["parameters"]:  # the combination the torques fix, with its interval
                    low, high = entry["combination"]["ci95"]
                    assert f"= {entry['combination']['value']:.3g} (95 % {low:.3g}–{high:.3g})" in status
        if not (row["identified"] or row["bound_hit"] or partners):
            assert labels == ["not-identified"] and status.startswith("not identified")
        if row["relative_to"]:  # a strength says what it is relative to
            assert f"relative to {row['relative_to']}" in label


def test_each_parameter_shows_the_tables_interval_and_labels(runs):
    from synergysim.report import read_table

    out = runs["dynamometer"]
    parameters = read_table(out, "calibration_parameters")
    # the hidden legs give both cases: a strength the torques fix, fibre and tendon slack lengths that trade off
    assert parameters["identified"].any() and (parameters["confounded_with"].fillna("") != "").any()
    section = _section(out)
    _check_rows(section.rows, parameters, _confounded(out))
    assert "the study's EMG normalisation" in parameters.loc[parameters["kind"] == "strength", "relative_to"].iloc[0]


def test_each_subject_says_its_parameter_set_why_and_its_held_out_fit(runs):
    from synergysim.report import read_table

    out = runs["dynamometer"]
    fit = read_table(out, "calibration_fit")
    section = _section(out)
    assert list(section.subjects) == list(fit["subject"])
    prose = " ".join(section.paragraph_text)
    for row in fit.to_dict(orient="records"):
        text = section.subjects[row["subject"]]
        # the set and the reason, in the subject's own part, as text (not a table cell)
        assert f"Parameter set fitted: {row['parameter_set']}. Why: {row['parameter_set_reason']}" in text
        assert row["parameter_set_reason"] in prose
        assert "Leave-one-angle-out" in text and row["cv"] == "leave-one-angle-out"
        for metric, digits in (("cv_r2", 3), ("cv_rmse_nm", 2), ("cv_rmse_pct", 1), ("r2", 3), ("generic_r2", 3)):
            assert section.metrics[(row["subject"], metric)] == f"{row[metric]:.{digits}f}"
    # the two subjects were fitted to their own trials: their reasons differ (each one's peak)
    assert fit["parameter_set_reason"].nunique() == 2


def test_a_normative_calibration_says_which_parameter_is_on_its_bound_and_why(runs):
    from synergysim.report import read_table

    out = runs["normative"]
    parameters = read_table(out, "calibration_parameters")
    assert parameters["bound_hit"].any()  # the quadriceps' tendon slack length (calibration/normative.py)
    section = _section(out)
    _check_rows(section.rows, parameters, _confounded(out))
    page = (out / "report.html").read_text()
    assert '<h2 id="calibration">Calibration to normative values</h2>' in page
    for row in parameters[parameters["bound_hit"]].to_dict(orient="records"):
        # the note with the why, in the subject's notes, and the row pointing to it
        note = re.search(rf"<li>({re.escape(html.escape(row['name']))} is on its {row['at_bound']} bound [^<]*)</li>", page)
        assert note and "further into flexion than the bound allows" in note.group(1)
        shown = next(r for r in section.rows if r["data-parameter"] == row["name"] and r["subject"] == row["subject"])
        assert "see the notes above" in shown["cells"][-1]
    # the normative values it was fitted to, beside the calibrated model's active torque
    predictions = read_table(out, "calibration_predictions")
    for r in predictions[predictions["subject"] == "p1"].itertuples():
        assert (f"<tr><td>{r.knee_angle_deg:g}</td><td>{r.measured_nm:.1f}</td><td>{r.predicted_nm:.1f}</td>"
                f"<td>{r.generic_nm:.1f}</td></tr>") in page


def test_the_figure_draws_measured_against_the_models_active_torque(runs):
    """The figure's points are the predictions table's measured and predicted (active) torques, and
    its axes say so, with the task's positive direction."""
    from synergysim.report import read_table
    from synergysim.report.figures import calibration_figure, task_labels

    out = runs["dynamometer"]
    predictions, fit = read_table(out, "calibration_predictions"), read_table(out, "calibration_fit")
    figure = calibration_figure(predictions, fit, labels=task_labels({}))
    axis = figure.axes[0]
    assert axis.get_xlabel() == "measured torque, plateau − rest\n(N·m, extension positive)"
    assert axis.get_ylabel() == "model's active torque\n(N·m, extension positive)"
    held_out = predictions[(predictions["subject"] == "p1") & (predictions["fold"] == "cv")]
    points = {collection.get_label(): collection.get_offsets() for collection in axis.collections}
    np.testing.assert_allclose(points["calibrated (held out)"], held_out[["measured_nm", "predicted_nm"]].to_numpy())
    ankle = calibration_figure(predictions, fit, labels=task_labels({"model": {"joint": "ankle"}}))
    assert ankle.axes[0].get_ylabel() == "model's active torque\n(N·m, plantarflexion positive)"


def test_a_folder_without_intervals_is_shown_without_inventing_them(runs, tmp_path):
    """An older run's tables (no interval, no identified or confounded columns, no parameter set,
    extras without the subjects' notes): the report is written and says no interval was stored."""
    import json
    import shutil

    from synergysim.report import read_table, write_report

    out = tmp_path / "old"
    shutil.copytree(runs["dynamometer"], out)
    old = ["ci95_low", "ci95_high", "sd", "identified", "confounded_with", "relative_to"]
    read_table(out, "calibration_parameters").drop(columns=old).to_parquet(out / "calibration_parameters.parquet")
    read_table(out, "calibration_fit").drop(columns=["parameter_set", "parameter_set_reason", "confounded"]).to_parquet(
        out / "calibration_fit.parquet")
    extras = json.loads((out / "extras.json").read_text())
    extras["calibration"].pop("subjects")
    (out / "extras.json").write_text(json.dumps(extras))
    write_report(out)
    section = _section(out)
    assert len(section.rows) == len(read_table(out, "calibration_parameters"))
    for row in section.rows:
        assert row["data-status"].split() == ["no-interval"] and "data-ci95-low" not in row
        assert row["cells"][3] == "no interval" and row["cells"][-1] == "no interval stored (the run that wrote this folder gave none)"
    assert "Parameter set fitted" not in (out / "report.html").read_text()


READ_SECTION = """(() => {
  const rows = [...document.querySelectorAll('table.calibration-parameters tr[data-parameter]')];
  return {rows: rows.map(r => ({subject: r.closest('table').dataset.subject, name: r.dataset.parameter,
                               cells: [...r.cells].map(c => c.innerText.trim())})),
          reasons: [...document.querySelectorAll('.parameter-set-reason')].map(e => e.innerText),
          visible: [...document.querySelectorAll('.parameter-set-reason')].every(e => e.offsetHeight > 0)};
})()"""


def test_the_section_reads_the_same_in_chromium(runs, tmp_path):
    """What a reader sees in Chromium: each interval as the table's numbers, the reasons shown."""
    if find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    from synergysim.report import read_table

    out = runs["dynamometer"]
    page = check_page(out / "report.html", tmp_path / "report.png", evaluate=READ_SECTION)
    assert page["errors"] == []
    parameters = read_table(out, "calibration_parameters").set_index(["subject", "name"])
    seen = page["value"]["rows"]
    assert len(seen) == len(parameters)
    for row in seen:
        stored = parameters.loc[(row["subject"], row["name"])]
        assert row["cells"][3] == f"{stored['ci95_low']:.3f} – {stored['ci95_high']:.3f}"
        assert row["cells"][-1].startswith("identified") == bool(stored["identified"])
    assert page["value"]["reasons"] == list(read_table(out, "calibration_fit")["parameter_set_reason"])
    assert page["value"]["visible"]
