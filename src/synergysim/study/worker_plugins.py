"""Dask worker plugins of a local cluster (imported only where Dask is: :mod:`executors` defers it)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class ParseThreads(WorkerPlugin):
    """A Dask worker plugin: pandas parses a CSV file on at most ``threads`` threads in each
    worker (``mode.max_threads``). pandas splits a large file over every core by default; with one
    worker per core those threads take the cores the other workers use (two processes parsing the
    paper-scale study's files side by side on 2 cores: 0.94 s with pandas' default, 0.80 s with one
    thread each; benchmarks/README.md), so a local cluster gives each worker its share of the cores."""

    name = "synergysim-parse-threads"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker):
        import pandas as pd

        pd.set_option("mode.max_threads", self.threads)
