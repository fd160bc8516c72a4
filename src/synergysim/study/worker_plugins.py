"""Dask worker plugins of a local cluster (imported only where Dask is: :mod:`executors` defers it)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin


class ParseThreads(WorkerPlugin):
    """A Dask worker plugin: pandas parses a CSV file on at most ``threads`` threads in each
    worker (``mode.max_threads``). pandas splits a large file over every core by default; with one
    worker per core that is threads fighting for the cores the other workers use (about a third
    more CPU per recording unit at --workers 2 on 2 cores), so a local cluster gives each worker its
    share of the cores."""

    name = "synergysim-parse-threads"

    def __init__(self, threads: int):
        self.threads = int(threads)

    def setup(self, worker):
        import pandas as pd

        pd.set_option("mode.max_threads", self.threads)
