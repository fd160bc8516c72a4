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
