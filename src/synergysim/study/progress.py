"""Progress over the stages of a study run, on stderr: a live bar per stage on a terminal, one
line per stage otherwise, one line per unit, or only errors."""

from __future__ import annotations

import sys
import time

from synergysim.errors import check_option


class Progress:
    """Progress over the stages of a run, on stderr (stdout stays clean for ``--json``).

    ``mode``:

    - ``"auto"``: ``"rich"`` when the stream is a terminal, ``"stages"`` otherwise;
    - ``"rich"``: a live bar per stage with the units done, the elapsed and the remaining time;
    - ``"stages"``: one line per stage when it ends (units, how many cached/computed/failed, seconds);
    - ``"plain"``: one line per unit (the log a script can follow unit by unit);
    - ``"quiet"``: only errors (:meth:`error`: a recording or trial that failed);
    - ``"none"``: nothing.

    ``stage_seconds`` holds each stage's wall time (from :meth:`stage` to its last unit), which the
    run records in its provenance and its report.
    """

    MODES = ("auto", "rich", "stages", "plain", "quiet", "none")

    def __init__(self, mode="auto", *, stream=None):
        check_option("progress", mode, (*self.MODES, None))
        self.stream = stream if stream is not None else sys.stderr
        if mode == "auto":
            mode = "rich" if getattr(self.stream, "isatty", lambda: False)() else "stages"
        self.mode = mode or "none"
        self.stage_seconds: dict[str, float] = {}
        self._bar = None
        self._tasks: dict = {}
        self._counts: dict = {}
        if self.mode == "rich":
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress as RichProgress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            console = Console(file=self.stream, force_terminal=True, stderr=self.stream is sys.stderr)
            self._bar = RichProgress(TextColumn("{task.description:<12}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=console,
                                     transient=False)
            self._bar.start()

    def stage(self, name: str, total: int) -> None:
        """A stage of ``total`` units starts."""
        if self.mode == "rich":
            self._tasks[name] = self._bar.add_task(name, total=total)
        self._counts[name] = {"done": 0, "total": int(total), "cached": 0, "computed": 0, "failed": 0,
                              "started": time.perf_counter()}
        if self.mode == "plain":
            self._write(f"{name}: {total} unit(s)")
        if total == 0:
            self._finish(name)

    def advance(self, name: str, unit: str, status: str) -> None:
        """One unit of the stage ``name`` is done; ``status`` starts with cached, computed or failed."""
        counts = self._counts[name]
        counts["done"] += 1
        kind = status.split()[0] if status else ""
        if kind in ("cached", "computed", "failed"):
            counts[kind] += 1
        if self.mode == "rich":
            self._bar.update(self._tasks[name], advance=1)
        elif self.mode == "plain":
            self._write(f"{name} {counts['done']}/{counts['total']} {unit}: {status}")
        if counts["done"] == counts["total"]:
            self._finish(name)

    def _finish(self, name: str) -> None:
        counts = self._counts[name]
        seconds = time.perf_counter() - counts["started"]
        self.stage_seconds[name] = round(self.stage_seconds.get(name, 0.0) + seconds, 3)
        if self.mode == "stages":
            parts = [f"{counts[k]} {k}" for k in ("cached", "computed", "failed") if counts[k]]
            detail = f" ({', '.join(parts)})" if parts else ""
            self._write(f"{name}: {counts['total']} unit(s){detail} in {seconds:.2f} s")

    def log(self, message: str) -> None:
        """An information line (not shown with ``quiet``)."""
        if self.mode == "rich":
            self._bar.console.log(message)
        elif self.mode in ("plain", "stages"):
            self._write(message)

    def warn(self, message: str) -> None:
        """A warning (not shown with ``quiet``)."""
        if self.mode == "rich":
            self._bar.console.log(f"[yellow]{message}[/yellow]")
        elif self.mode in ("plain", "stages"):
            self._write(f"warning: {message}")

    def error(self, message: str) -> None:
        """An error the run goes on after (a recording that failed): shown in every mode but ``none``."""
        if self.mode in ("quiet", "plain", "stages"):
            self._write(f"failed: {message}")
        elif self.mode == "rich":
            self._bar.console.log(f"[red]{message}[/red]")

    def _write(self, message: str) -> None:
        print(f"synergysim: {message}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
