"""Progress on stderr: a live rich bar per stage on a terminal (counts, time left), one line per
stage otherwise, one line per unit on request, only errors when quiet; each stage's wall time kept."""

from __future__ import annotations

import io
import re

from synergysim.study.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _feed(progress):
    progress.stage("recording", 2)
    progress.advance("recording", "a.csv", "computed (0.10 s)")
    progress.advance("recording", "b.csv", "failed (binary file)")
    progress.stage("trial", 3)
    for unit in ("a.csv#1", "a.csv#2", "a.csv#3"):
        progress.advance("trial", unit, "cached" if unit.endswith("1") else "computed")
    progress.close()
    return progress


def test_a_terminal_gets_a_live_bar_per_stage_with_counts_and_the_time_left():
    stream = _Terminal()
    progress = Progress("auto", stream=stream)
    assert progress.mode == "rich"
    _feed(progress)
    text = stream.getvalue()
    assert "\x1b[" in text  # a live (redrawn) display, not plain lines
    assert re.search(r"recording\s.*━.*2/2", text) and re.search(r"trial\s.*━.*3/3", text)
    assert "left" in text and re.search(r"\d:\d\d:\d\d", text)  # elapsed and remaining time
    assert "synergysim: trial 1/3" not in text


def test_not_a_terminal_gets_one_line_per_stage_with_its_time():
    progress = Progress("auto", stream=io.StringIO())
    assert progress.mode == "stages"
    lines = _feed(progress).stream.getvalue().splitlines()
    assert len(lines) == 2
    assert re.fullmatch(r"synergysim: recording: 2 unit\(s\) \(1 computed, 1 failed\) in \d+\.\d\d s", lines[0])
    assert re.fullmatch(r"synergysim: trial: 3 unit\(s\) \(1 cached, 2 computed\) in \d+\.\d\d s", lines[1])
    assert list(progress.stage_seconds) == ["recording", "trial"]
    assert all(seconds >= 0 for seconds in progress.stage_seconds.values())


def test_plain_gets_one_line_per_unit():
    progress = Progress("plain", stream=_Terminal())
    lines = _feed(progress).stream.getvalue().splitlines()
    assert lines == ["synergysim: recording: 2 unit(s)", "synergysim: recording 1/2 a.csv: computed (0.10 s)",
                     "synergysim: recording 2/2 b.csv: failed (binary file)",
                     "synergysim: trial: 3 unit(s)", "synergysim: trial 1/3 a.csv#1: cached",
                     "synergysim: trial 2/3 a.csv#2: computed", "synergysim: trial 3/3 a.csv#3: computed"]


def test_quiet_prints_only_errors():
    progress = Progress("quiet", stream=_Terminal())
    progress.log("study: 2 file(s)")
    progress.warn("a.csv: a reader's warning")
    progress.error("c.csv: not a recording")
    lines = _feed(progress).stream.getvalue().splitlines()
    assert lines == ["synergysim: failed: c.csv: not a recording"]
    assert set(progress.stage_seconds) == {"recording", "trial"}  # still timed


def test_none_writes_nothing():
    stream = _Terminal()
    _feed(Progress("none", stream=stream))
    assert stream.getvalue() == ""


def test_an_empty_stage_is_timed_and_reported_at_once():
    progress = Progress("stages", stream=io.StringIO())
    progress.stage("trial", 0)
    assert progress.stream.getvalue().startswith("synergysim: trial: 0 unit(s) in ")
    assert "trial" in progress.stage_seconds
