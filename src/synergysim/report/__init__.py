"""The HTML report and the figures of a study run, from its stored results (recomputes nothing)."""

from synergysim.report.html import write_report

__all__ = ["write_report"]
