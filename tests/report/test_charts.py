"""The data the report's browser charts draw (``report.charts``): planted tables come back as the
numbers each chart shows, and the vendored plotting library is the published file, shipped as
package data."""

from __future__ import annotations

import hashlib
import re
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from synergysim.report import charts


def test_activations_chart_holds_each_subjects_mean_and_sd_per_angle():
    rows = [{"subject": s, "knee_angle_deg": a, "muscle": m, "trial": t, "activation": v}
            for s, a, m, values in (("p1", 0.0, "VL", (0.2, 0.4)), ("p1", 60.0, "VL", (0.6, 0.8)),
                                    ("p2", 60.0, "VL", (0.1, 0.3)), ("p1", 0.0, "RF", (0.5, 0.5)))
            for t, v in enumerate(values)]
    chart = charts.activations_chart(pd.DataFrame(rows))
    assert chart["angles"] == [0.0, 60.0] and chart["subjects"] == ["p1", "p2"]
    assert list(chart["muscles"]) == ["RF", "VL"]  # the channel table's order
    np.testing.assert_allclose(chart["muscles"]["VL"]["mean"][0], [0.3, 0.7])
    assert chart["muscles"]["VL"]["mean"][1][0] is None  # p2 has no trial at 0 deg: a gap, not a zero
    assert abs(chart["muscles"]["VL"]["mean"][1][1] - 0.2) < 1e-12
    np.testing.assert_allclose(chart["muscles"]["VL"]["sd"][0], [np.std([0.2, 0.4], ddof=1)] * 2)


def test_torques_chart_shows_the_active_torque_and_the_measured_per_trial():
    torques = pd.DataFrame({
        "recording": ["a", "a", "b"], "subject": ["p1"] * 3, "knee_angle_deg": [60.0, 60.0, 0.0], "trial": [2, 1, 1],
        "method": ["static"] * 3, "muscle_torque_nm": [110.0, 120.0, 90.0], "active_torque_nm": [100.0, 105.0, 80.0],
        "measured_torque_nm": [98.0, np.nan, 85.0]})
    submaximal = pd.DataFrame({"recording": ["a", "a"], "trial": [1, 2], "submaximal": [False, True]})
    chart = charts.torques_chart(torques, submaximal)
    (p1,) = chart["subjects"]
    assert chart["column"] == "active_torque_nm"
    assert p1["recording"] == ["b", "a", "a"] and p1["trial"] == [1, 1, 2]  # by angle, then trial
    assert p1["model"] == [80.0, 105.0, 100.0] and p1["muscle"] == [90.0, 120.0, 110.0]
    assert p1["measured"] == [85.0, None, 98.0] and p1["submaximal"] == [False, False, True]
    older = charts.torques_chart(torques.drop(columns=["active_torque_nm", "measured_torque_nm"]), None)
    assert older["column"] == "muscle_torque_nm" and older["subjects"][0]["model"] == [90.0, 120.0, 110.0]
    assert older["subjects"][0]["measured"] is None


def test_page_json_cannot_close_its_script_element():
    text = charts.page_json({"name": "</script><b>&"})
    assert "<" not in text and ">" not in text and "&" not in text
    assert charts.page_json({"x": [1.5, None]}) == '{"x":[1.5,null]}'


def test_the_vendored_library_is_the_published_file_and_ships_as_package_data():
    vendor = resources.files("synergysim.report") / "vendor"
    table = (vendor / "README.md").read_text()
    for name in charts.VENDOR.values():
        (digest,) = re.findall(rf"`{re.escape(name)}` \| `[^`]+` \| `([0-9a-f]{{64}})`", table)
        assert hashlib.sha256((vendor / name).read_bytes()).hexdigest() == digest, name
    assert "Permission is hereby granted" in (vendor / charts.VENDOR["licence"]).read_text()
    style, script = charts.chart_script()
    assert script.startswith("/*! uPlot: The MIT License") and "</script" not in script
    assert "synergysimCharts" in script and ".u-legend" in style
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    data = tomllib.loads(pyproject.read_text())["tool"]["setuptools"]["package-data"]["synergysim"]
    assert {"report/vendor/*", "report/charts.js"} <= set(data)


def test_leg_chart_colours_each_muscle_by_activation_and_names_it_where_the_png_does():
    """Known answer: coolwarm's ends are Moreland's (2009) blue (59, 76, 192) for 0 and red
    (180, 4, 38) for 1; a name sits at draw_leg's place along its path (VL: 45 % of it, on the
    anterior side of a thigh along +x, i.e. above it), a second name near it stacked further out."""
    leg = {"subject": "p1", "knee_angle_deg": 0.0, "trial": 1, "muscle_torque_nm": 100.0, "counter_torque_nm": -5.0,
           "geometry": {"angle_deg": 0.0, "joints": {"hip": [0.0, 0.0], "knee": [0.4, 0.0], "ankle": [0.8, 0.0]},
                        "muscles": {"vas_lat_r": [[0.0, 0.05], [0.4, 0.05]], "rect_fem_r": [[0.0, 0.06], [0.3, 0.06]],
                                    "semiten_r": [[0.0, -0.05], [0.5, -0.05]], "vas_int_r": [[0.1, 0.0], [0.4, 0.0]]},
                        "activations": {"vas_lat_r": 1.0, "rect_fem_r": 0.5, "semiten_r": 0.0},
                        "labels": {"vas_lat_r": "VL", "rect_fem_r": "VM", "semiten_r": "ST"}}}
    chart = charts.leg_chart(leg)
    muscles = {m["name"]: m for m in chart["muscles"]}
    assert muscles["vas_lat_r"]["colour"] == "#b40426" and muscles["semiten_r"]["colour"] == "#3b4cc0"
    assert muscles["vas_int_r"]["activation"] == 0.0 and muscles["vas_int_r"]["label"] is None  # unnamed, passive
    np.testing.assert_allclose(muscles["vas_lat_r"]["anchor"], [0.18, 0.05])
    assert muscles["vas_lat_r"]["normal"] == [0.0, 1.0] and muscles["vas_lat_r"]["offset"] == 11
    np.testing.assert_allclose(muscles["rect_fem_r"]["anchor"], [0.21, 0.06])  # VM at 70 %, 3 cm from VL's
    assert muscles["rect_fem_r"]["offset"] == 22  # on the same side: stacked one step further out
    np.testing.assert_allclose(muscles["semiten_r"]["anchor"], [0.125, -0.05])
    assert muscles["semiten_r"]["normal"] == [0.0, -1.0]  # posterior: below the thigh
    assert chart["chain"] == [[0.0, 0.0], [0.4, 0.0], [0.8, 0.0]] and chart["counter_torque_nm"] == -5.0
    assert chart["bed"] == [-0.6, pytest.approx(0.32), -0.12, -0.08]
    assert chart["bar"][0] == "#3b4cc0" and chart["bar"][-1] == "#b40426"
    assert charts.leg_chart(None) is None


def test_leg_chart_names_the_muscles_where_draw_leg_does():
    """The page's leg and the PNG's (:func:`synergysim.model.picture.draw_leg`) put each name at the
    same point of its path."""
    from synergysim.model.picture import draw_leg

    leg = {"subject": "p1", "knee_angle_deg": 60.0, "trial": 2, "muscle_torque_nm": 80.0, "counter_torque_nm": 3.0,
           "geometry": {"angle_deg": 60.0, "joints": {"hip": [0.0, 0.7], "knee": [0.42, 0.7], "ankle": [0.62, 0.35]},
                        "muscles": {"vas_lat_r": [[0.2, 0.74], [0.3, 0.76], [0.44, 0.72]],
                                    "vas_med_r": [[0.25, 0.73], [0.43, 0.71]],
                                    "med_gas_r": [[0.4, 0.66], [0.5, 0.5], [0.6, 0.33]]},
                        "activations": {"vas_lat_r": 0.9, "vas_med_r": 0.7, "med_gas_r": 0.2},
                        "labels": {"vas_lat_r": "VL", "vas_med_r": "VM", "med_gas_r": "MG"}}}
    chart = charts.leg_chart(leg)
    figure = draw_leg(leg["geometry"], counter_torque_nm=3.0)
    placed = {text.get_text(): text.xy for text in figure.axes[0].texts if hasattr(text, "xy")}
    for muscle in chart["muscles"]:
        np.testing.assert_allclose(muscle["anchor"], placed[muscle["label"]], rtol=1e-12)
