"""Progress: a rich bar over the units on a terminal, plain log lines otherwise, all on stderr."""

from __future__ import annotations

import io

from synergysim.study.runner import Progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _feed(progress):
    progress.stage("trial", 3)
    for unit in ("a.csv#1", "a.csv#2", "a.csv#3"):
        progress.advance("trial", unit, "computed")
    progress.close()


def test_a_terminal_gets_the_rich_bar():
    stream = _Terminal()
    progress = Progress("auto", stream=stream)
    assert progress.mode == "rich"
    _feed(progress)
    text = stream.getvalue()
    assert "3/3" in text and "━" in text  # rich's bar with the count of units done
    assert "synergysim: trial 1/3" not in text


def test_not_a_terminal_or_quiet_gets_plain_lines():
    for mode, stream in (("auto", io.StringIO()), ("plain", _Terminal())):
        progress = Progress(mode, stream=stream)
        assert progress.mode == "plain"
        _feed(progress)
        lines = stream.getvalue().splitlines()
        assert lines == ["synergysim: trial: 3 unit(s)", "synergysim: trial 1/3 a.csv#1: computed",
                         "synergysim: trial 2/3 a.csv#2: computed", "synergysim: trial 3/3 a.csv#3: computed"]


def test_none_writes_nothing():
    stream = _Terminal()
    _feed(Progress("none", stream=stream))
    assert stream.getvalue() == ""
