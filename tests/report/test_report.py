"""The HTML report: one self-contained file, rendered from stored results only, that a browser opens
without errors and with every image loaded."""

from __future__ import annotations

import random
import re
import shutil
import sys
from pathlib import Path
from urllib.parse import unquote

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from browser import check_page, find_chromium  # noqa: E402
from synergysim.report import write_report  # noqa: E402
from synergysim.report.html import SECTIONS  # noqa: E402
from synergysim.study import run_study  # noqa: E402

CONFIG = {"evolve": {"solver": "static-opt"}, "report": {"dpi": 40, "localisation_figures": 1}}


@pytest.fixture(scope="module")
def run_with_a_failure(tmp_path_factory):
    """A 1 subject x 2 angles x 3 trials study plus one corrupt file, run once: (output folder, study)."""
    from synergysim.simulation import write_study

    root = tmp_path_factory.mktemp("report")
    study = root / "study"
    write_study(study, subjects=1, angles=(0, 60), trials=3, seed=5)
    corrupt = study / "Supine" / "20deg" / "p1" / "p1_20deg.csv"
    corrupt.parent.mkdir(parents=True)
    corrupt.write_bytes(random.Random(0).randbytes(1000))  # fixed: a few random byte strings read as a text table
    result = run_study(study, CONFIG, out=root / "out", progress="none")
    assert result.exit_code == 3
    return root / "out", study


def test_report_is_self_contained_with_every_section(run_with_a_failure):
    out, _ = run_with_a_failure
    page = (out / "report.html").read_text()
    for key, title in SECTIONS:
        assert f'id="{key}"' in page and title in page
    images = re.findall(r'src="([^"]*)"', page)
    assert all(s.startswith("data:") for s in images), [s[:40] for s in images if not s.startswith("data:")]
    assert 'data-chart="leg"' in page  # the leg picture, drawn by the page from leg_geometry.json
    # nothing fetched: the plotting library and the figures' data are in the page, with uPlot's licence
    assert "<script src" not in page and 'rel="stylesheet"' not in page
    assert "Copyright (c) 2022 Leon Sorokin" in page and 'id="synergysim-figure-data"' in page
    links = [s for s in re.findall(r'href="([^"]*)"', page) if not s.startswith(("data:", "#"))]
    assert links == []  # no figure files unless asked for (synergysim report --figures)
    # the failure is named, with its reason, and the glance says the run was incomplete
    assert "Supine/20deg/p1/p1_20deg.csv" in page and "binary file of unknown format" in page
    assert "1 failure(s)" in page
    # one localisation figure inline, the other a click away (drawn when opened)
    assert page.count("<details><summary>Supine/") == 1
    assert page.count('data-chart="localisation"') == 2
    # the leg section names the model muscles each channel drives (from provenance)
    assert "Channels driving the model" in page and "<td>vas_lat_r</td>" in page
    assert "<td>static-opt</td>" in page  # the solver at the glance


def test_the_glance_says_which_ga_ran():
    """The comparison table's ``batched`` column, in words (the default batches every GA run)."""
    import pandas as pd

    from synergysim.report.html import _solver_text

    ga = {"evolve": {"solver": "ga"}}
    assert _solver_text(ga, pd.DataFrame({"batched": [True, True]})).startswith("ga (batched: every run")
    assert _solver_text(ga, pd.DataFrame({"batched": [False]})) == "ga (pymoo, one run at a time)"
    assert _solver_text(ga, pd.DataFrame({"batched": [True, False]})) == "ga (batched and pymoo runs)"
    assert _solver_text({"evolve": {"solver": "cmaes"}}, pd.DataFrame({"batched": [False]})) == "cmaes"


def test_a_run_stores_each_recordings_figure_data_and_draws_no_picture(run_with_a_failure):
    """By default a run writes the figures' data (``[report] figures = "browser"``), not PNGs:
    one ``.npz`` per analysed recording, whose trials are the trials table's."""
    from synergysim.report import read_table
    from synergysim.report.figure_data import read_npz

    out, _ = run_with_a_failure
    trials = read_table(out, "trials")
    stored = sorted((out / "figures" / "localisation").glob("*.npz"))
    assert [p.stem.replace("__", "/") for p in stored] == sorted(trials["recording"].unique())
    assert (out / "figures" / "spectrum.npz").is_file()
    assert [p for p in (out / "figures").rglob("*") if p.suffix in (".png", ".svg")] == []
    for path in stored:
        data = read_npz(path)
        rows = trials[trials["recording"] == path.stem.replace("__", "/")].sort_values("trial")
        assert data["trial"].tolist() == rows["trial"].tolist()
        assert data["start_s"].tolist() == rows["start_s"].tolist() and data["end_s"].tolist() == rows["end_s"].tolist()
        assert data["emg_mv"].shape == (7, 2400)  # 1200 runs' minimum and maximum per muscle


def test_report_renders_from_stored_results_alone(run_with_a_failure, tmp_path):
    out, study = run_with_a_failure
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "cache")
    (copy / "report.html").unlink()
    moved = tmp_path / "study-moved-away"
    shutil.move(study, moved)  # neither the study nor the cache is needed to render
    try:
        write_report(copy)
    finally:
        shutil.move(moved, study)
    assert (copy / "report.html").read_bytes() == (out / "report.html").read_bytes()


#: In the page: open every folded figure, wait for them to be drawn, then each chart's data (its
#: uPlot instance's arrays) and each recording's trials as the page holds them.
READ_CHARTS = r"""new Promise(resolve => {
  document.querySelectorAll("details").forEach(d => { d.open = true; });
  setTimeout(() => resolve({
    charts: Object.fromEntries(Object.entries(window.synergysimCharts).map(([k, u]) => [k, u.data.map(a => Array.from(a))])),
    trials: Object.fromEntries(Object.entries(window.synergysimFigureData.localisation).map(([k, d]) => [k, d.trials])),
    canvases: document.querySelectorAll("div.chart canvas").length,
    leg: [...document.querySelectorAll("svg.leg polyline[data-muscle]")].map(p => [p.dataset.muscle,
      +p.dataset.activation, p.getAttribute("stroke"), p.getAttribute("points").split(" ").length]),
    legLabels: [...document.querySelectorAll("svg.leg text[data-label]")].map(t => t.textContent),
    legArrow: document.querySelectorAll("svg.leg path.counter-torque").length}), 800);
}).then(page => interact().then(interaction => ({...page, interaction})));
function interact() {  // hover a recording's first trial on the torque chart; zoom one localisation panel
  const charts = window.synergysimCharts, [torques] = Object.keys(charts).filter(k => k.startsWith("torques:")).sort();
  const u = charts[torques];
  u.setCursor({left: u.valToPos(0, "x"), top: 20});
  const legend = [...u.root.querySelectorAll(".u-legend .u-series")].map(
    row => [row.querySelector(".u-label").textContent, row.querySelector(".u-value").textContent]);
  const [emg] = Object.keys(charts).filter(k => k.endsWith(":emg")).sort(), stem = emg.slice(0, -4);
  charts[emg].setScale("x", {min: 1.0, max: 2.5});  // uPlot applies it in a moment
  return new Promise(resolve => setTimeout(() => resolve({torques, legend, zoomed: ["spectrogram", "curve", "emg"].map(
    p => [charts[stem + ":" + p].scales.x.min, charts[stem + ":" + p].scales.x.max])}), 200));
}"""


def test_report_passes_the_browser_test(run_with_a_failure, tmp_path):
    """Opened in Chromium: no error, every figure drawn, and the numbers each figure draws are the
    tables' (the torques table's active torque per trial, the activations' means per subject and
    angle, the comparison's mean similarity, each recording's trial spans)."""
    if find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    import numpy as np

    from synergysim.report import read_table
    from synergysim.report.charts import similarity_table

    out, _ = run_with_a_failure
    screenshot = out / "report.png"
    page = check_page(out / "report.html", screenshot, evaluate=READ_CHARTS)
    assert page["errors"] == []
    assert page["title"] == "synergysim report"
    assert all(image["complete"] and image["naturalWidth"] > 0 for image in page["images"]), page["images"]
    assert screenshot.stat().st_size > 10_000
    charts, trials = page["value"]["charts"], page["value"]["trials"]
    table = read_table(out, "trials")
    recordings = sorted(table["recording"].unique())
    for recording in recordings:  # every recording's three panels drawn, folded ones once opened
        for panel in ("spectrogram", "curve", "emg"):
            assert f"localisation:{recording}:{panel}" in charts
        rows = table[table["recording"] == recording].sort_values("trial")
        assert trials[recording]["start_s"] == rows["start_s"].tolist()
        assert trials[recording]["end_s"] == rows["end_s"].tolist()
        assert len(charts[f"localisation:{recording}:emg"]) == 1 + 7  # time and one series per muscle
    torques = read_table(out, "torques")
    for subject, part in torques.groupby("subject"):
        part = part.sort_values(["knee_angle_deg", "trial", "recording"])
        x, model, *_ = charts[f"torques:{subject}"]
        np.testing.assert_allclose(model, part["active_torque_nm"], rtol=1e-12)
        assert not np.allclose(model, part["muscle_torque_nm"])  # the active torque, not the total
    activations = read_table(out, "activations")
    means = activations.groupby(["muscle", "subject", "knee_angle_deg"])["activation"].mean()
    for muscle in activations["muscle"].unique():
        angles, *series = charts[f"activations:{muscle}"]
        assert angles == sorted(activations["knee_angle_deg"].unique())
        for subject, values in zip(sorted(activations["subject"].unique()), series):
            np.testing.assert_allclose(values, [means[(muscle, subject, a)] for a in angles], rtol=1e-12)
    similarity = similarity_table(read_table(out, "comparison"))
    angles, *cosine = charts["similarity:cosine_mean"]
    np.testing.assert_allclose(cosine[0], similarity.sort_values("knee_angle_deg")["cosine_mean"], rtol=1e-12)
    assert page["value"]["canvases"] >= 3 * len(recordings) + 7 + 2
    # interactive: hovering a trial gives its recording, number and torque; a recording's panels zoom together
    interaction = page["value"]["interaction"]
    first = torques[torques["subject"] == interaction["torques"].split(":", 1)[1]].sort_values(
        ["knee_angle_deg", "trial", "recording"]).iloc[0]
    legend = dict(interaction["legend"])
    assert legend["trial"] == f"{first['recording']} trial {first['trial']} ({first['knee_angle_deg']:g}°)"
    assert legend["model, active (N·m)"] == f"{float(first['active_torque_nm']):.4g}", legend
    assert interaction["zoomed"] == [[1.0, 2.5]] * 3
    # the leg picture: every muscle path of leg_geometry.json, at its activation, in matplotlib's
    # coolwarm (the PNG's colours), named by its channel, and the counter torque's arrow
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    from synergysim.report import read_document

    geometry = read_document(out, "leg_geometry")["geometry"]
    activations = geometry["activations"]
    assert [m for m, *_ in page["value"]["leg"]] == list(geometry["muscles"])
    for muscle, activation, stroke, points in page["value"]["leg"]:
        assert activation == activations.get(muscle, 0.0)
        assert stroke == to_hex(colormaps["coolwarm"](float(activation)))  # a float: an int picks a table entry
        assert points == len(geometry["muscles"][muscle])
    assert sorted(page["value"]["legLabels"]) == sorted(geometry["labels"].values())
    assert page["value"]["legArrow"] == 1


def test_browser_check_catches_errors_and_broken_images(tmp_path):
    """The check itself can fail: a page with a script error and an undecodable image."""
    if find_chromium() is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"><title>bad</title></head><body>'
                   '<img alt="broken" src="data:image/png;base64,AAAA"><script>undefinedFunction();</script></body></html>')
    page = check_page(bad, tmp_path / "bad.png")
    assert len(page["errors"]) == 1 and "undefinedFunction" in page["errors"][0]
    assert page["images"] == [{"alt": "broken", "complete": True, "naturalWidth": 0}]


def test_leg_picture_is_to_scale_with_readable_labels(run_with_a_failure):
    """The leg picture: equal axes (1 m = 1 m) around the leg, not a strip widened by the bed, the
    muscle names and the counter torque legible (no two texts overlap)."""
    import itertools

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from synergysim.report import read_document
    from synergysim.report.figures import leg_figure

    out, _ = run_with_a_failure
    figure = leg_figure(read_document(out, "leg_geometry"))
    axes = figure.axes[0]
    assert axes.get_aspect() == 1.0
    FigureCanvasAgg(figure).draw()
    renderer = figure.canvas.get_renderer()
    (x0, x1), (y0, y1) = axes.get_xlim(), axes.get_ylim()
    box = axes.get_window_extent(renderer)
    assert box.height / box.width == pytest.approx((y1 - y0) / (x1 - x0), rel=0.02)  # to scale
    assert x1 - x0 < 1.5 and (y1 - y0) / (x1 - x0) > 0.3  # the leg (about 1 m) fills the picture
    for line in axes.get_lines():  # bones and muscles inside the limits
        xy = line.get_xydata()
        assert (xy[:, 0] >= x0).all() and (xy[:, 0] <= x1).all() and (xy[:, 1] >= y0).all() and (xy[:, 1] <= y1).all()
    texts = [t for t in axes.texts if t.get_text()]
    assert {t.get_text() for t in texts} >= {"RF", "VL", "VM", "ST", "BF", "MG", "TA"}
    assert any("counter torque" in t.get_text() for t in texts)
    extents = [(t.get_text(), t.get_window_extent(renderer)) for t in texts]
    overlapping = [(a, b) for (a, ea), (b, eb) in itertools.combinations(extents, 2) if ea.overlaps(eb)]
    assert overlapping == []
    assert all(t.get_fontsize() >= 8 for t in texts)


def test_figure_files_on_request_from_the_stored_results(run_with_a_failure, tmp_path, capsys):
    """``synergysim report OUT --figures png`` draws every figure with matplotlib from what the run
    stored (the study and the cache gone), one localisation PNG per recording, and links them;
    ``--figures svg`` the same as SVG."""
    import json

    from PIL import Image

    from synergysim.cli import main as cli

    def main(argv):  # the exit code
        with pytest.raises(SystemExit) as exit_:
            cli(argv)
        return exit_.value.code

    out, _ = run_with_a_failure
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "cache")
    assert main(["report", str(copy), "--figures", "png", "--dpi", "30", "--json"]) == 0
    written = json.loads(capsys.readouterr().out)["figures"]
    names = {Path(p).relative_to(copy).as_posix() for p in written}
    assert {"figures/torques.png", "figures/activations.png", "figures/natural_vs_evolved.png", "figures/spectrum.png",
            "figures/leg.png"} <= names
    stored = sorted((copy / "figures" / "localisation").glob("*.npz"))
    assert {f"figures/localisation/{p.stem}.png" for p in stored} <= names
    with Image.open(copy / "figures" / "localisation" / f"{stored[0].stem}.png") as image:
        assert image.size == (240, 162)  # 8 x 5.4 inches at 30 dpi
    page = (copy / "report.html").read_text()
    assert all(f'href="{name}"' in page.replace("%5B", "[").replace("%5D", "]") for name in names)
    assert main(["report", str(copy), "--figures", "svg"]) == 0
    assert (copy / "figures" / "torques.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    assert main(["report", str(copy), "--dpi", "30"]) == 2  # --dpi without --figures
    assert "--figures" in capsys.readouterr().err


def test_a_run_asked_for_png_writes_the_figures_drawn_from_what_it_stored(tmp_path):
    """``[report] figures = "png"``: the run writes every figure as a PNG file, the same bytes as
    drawing them again from the stored results (``write_figures``), and the report links them."""
    from synergysim.report.figures import write_figures
    from synergysim.simulation import write_study

    study = tmp_path / "study"
    write_study(study, subjects=1, angles=(20, 90), trials=3, seed=2)
    out = tmp_path / "out"
    result = run_study(study, {"evolve": {"solver": "static-opt"}, "report": {"figures": "png", "dpi": 30}}, out=out,
                       progress="none")
    assert result.exit_code == 0
    pngs = {p.relative_to(out).as_posix(): p.read_bytes() for p in (out / "figures").rglob("*.png")}
    assert {"figures/torques.png", "figures/activations.png", "figures/synergies.png"} <= set(pngs)
    assert len([name for name in pngs if name.startswith("figures/localisation/")]) == 2
    assert all(data.startswith(b"\x89PNG") for data in pngs.values())
    again = write_figures(out, "png")
    assert {p.relative_to(out).as_posix(): p.read_bytes() for p in again} == pngs
    page = (out / "report.html").read_text()
    assert 'href="figures/torques.png"' in page


def test_tables_in_the_page_are_the_text_pandas_writes(run_with_a_failure):
    """The report writes its tables a column at a time; the text is pandas' ``to_html`` of the same
    frame, for the run's tables and for the values pandas prints in its own way (NaN and None,
    infinities, negative zero, HTML characters, tabs and line ends, numbers in an object column)."""
    import numpy as np
    import pandas as pd

    from synergysim.report import read_tables
    from synergysim.report.html import _html_table

    out, _ = run_with_a_failure
    edges = pd.DataFrame({"text": ["x<&>\"'", None, "z\tq\nr\r"], "objects": pd.Series(["a", None, np.nan], dtype=object),
                          "mixed": pd.Series([1, "a", None], dtype=object), "x": [-0.0, np.inf, np.nan],
                          "small": [1e-7, 123456.0, 0.5], "n": [1, -2, 3], "flag": [True, False, True],
                          "na": pd.Series(["a", pd.NA, "c"], dtype="string[python]")})
    frames = {**read_tables(out), "edges": edges}
    assert len(frames) > 10
    for name, frame in frames.items():
        expected = frame.to_html(index=False, border=0, float_format="{:.3g}".format, na_rep="", escape=True)
        assert _html_table(frame, "{:.3g}".format) == expected, name
