"""Where a study's units run (in this process, or on Dask distributed) and how they are reused:
each unit is looked up in the run's cache by its key, computed when missing, and cached as soon as
it is done, so a killed run resumes without redoing a finished unit.

A unit is cached, and its files written to the output folder, by the process that computed it
(:class:`UnitSink`: this one, or a worker of a local cluster, which sees the same folder), and
only what the run holds of it comes back: the workers encode and write in parallel, and the
client receives table rows and paths, not feature curves, figures and file bytes. On a running
scheduler (whose workers may not see the output folder) the results come back whole and this
process caches and writes them.
"""

from __future__ import annotations

import logging
import os
import threading
from dataclasses import dataclass
from typing import Callable

from synergysim.errors import InputError
from synergysim.study.store import UnitCache, check_cacheable


class MemoryCache(UnitCache):
    """The unit cache of a run without an output folder (nothing is reused between runs). It
    holds the results themselves, after checking they hold only what the folder's cache stores
    (:func:`synergysim.study.store.check_cacheable`), so a run behaves the same with or without one."""

    def __init__(self):  # no folder: the base class's root is not used
        self.root = None
        self.hits, self.misses, self.rejected = {}, {}, []
        self._store: dict = {}

    def get(self, kind, key, *, unit=None):
        if (kind, key) in self._store:
            self.hits[kind] = self.hits.get(kind, 0) + 1
            return self._store[(kind, key)]
        self.misses[kind] = self.misses.get(kind, 0) + 1
        return self.MISSING

    def put(self, kind, key, value, *, unit=None):
        check_cacheable(value)
        self._store[(kind, key)] = value

    def keys(self, kind):
        return {k for (c, k) in self._store if c == kind}

    def clear(self):
        self._store.clear()


@dataclass(frozen=True)
class UnitSink:
    """What becomes of a unit's result in the process that computed it: cached in the folder
    cache at ``cache_root`` (a failure is not cached) and reduced by ``keep(unit_id, result)`` to
    what the run holds (e.g. its files written to the output folder, their paths held instead of
    their bytes). Plain data and module-level callables, so it travels to a worker."""

    kind: str
    cache_root: str
    unit_version: str
    keep: Callable | None = None

    def __call__(self, unit_id: str, key: str, value: dict) -> dict:
        if "failure" not in value:
            UnitCache(self.cache_root, unit_version=self.unit_version).put(self.kind, key, value, unit=unit_id)
        return value if self.keep is None else self.keep(unit_id, value)


def sunk_unit(function, sink: UnitSink, unit_id: str, key: str, args: tuple) -> dict:
    """``function(*args)``, cached and kept by ``sink`` where it ran (a task of :func:`run_units`)."""
    return sink(unit_id, key, function(*args))


def sunk_group(group_function, sink: UnitSink, members: list, arguments: list) -> list[dict]:
    """``group_function(arguments)`` (one result per member ``(unit_id, key)``), each result cached
    and kept by ``sink`` where it ran (a task of :func:`run_units`)."""
    values = group_function(arguments)
    return [sink(unit_id, key, value) for (unit_id, key), value in zip(members, values)]


class Deferred:
    """A result computed when first asked for (:meth:`result`), in this process."""

    def __init__(self, function, args):
        self._function, self._args = function, args
        self._value, self._done = None, False

    def result(self):
        """The function's result (computed on the first call)."""
        if not self._done:
            self._value, self._done = self._function(*self._args), True
            self._function = self._args = None
        return self._value


class Submitted:
    """A result computed on a Dask worker (:meth:`DaskExecutor.later`), submitted as soon as the
    cluster is up; a worker lost on the way (killed, its connection closed) and it is computed in
    this process instead. The function's own exception (a bug) is raised by :meth:`result`."""

    def __init__(self, executor, function, args):
        self._executor, self._function, self._args = executor, function, args
        self._future = None  # submitted by the executor once its cluster is up (DaskExecutor._when_up)
        self._local = None

    @property
    def future(self):
        """The Dask future (an argument of a task submitted later: its result goes from worker to worker)."""
        self._executor._submit_waiting()
        return self._future

    def result(self):
        """The function's result, from the worker (waiting for it), or computed here if the worker was lost."""
        from concurrent.futures import CancelledError

        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker

        if self._local is None:
            try:
                value = self.future.result()
            except (KilledWorker, CancelledError, CommClosedError):
                value = self._function(*self._args)
            self._local = Deferred(lambda: value, ())
        return self._local.result()


class SerialExecutor:
    description = {"mode": "serial"}
    writes_where_computed = True  # the units' results are cached and written where they run

    def run(self, function, calls):
        for unit_id, args in calls:
            yield unit_id, function(*args)

    def prepare(self, function, *args):
        pass  # what the units will need is built by the first that needs it, in this process

    def wait_prepared(self):
        pass

    def later(self, function, *args) -> "Deferred":
        """``function(*args)``, computed in this process when its result is first asked for."""
        return Deferred(function, args)

    def close(self, *, wait: bool = True):
        pass

    def join(self):
        pass


class DaskExecutor:
    """Units on Dask distributed: a LocalCluster of ``workers`` processes, or a running scheduler."""

    def __init__(self, *, workers=None, scheduler=None):
        logging.getLogger("distributed").setLevel(logging.WARNING)
        self._cluster = None
        self._client = None
        self._starting = None  # the thread that starts a local cluster (this process hashes the inputs meanwhile)
        self._start_error = None
        self._closing = None  # the thread that disconnects (close)
        self._prepared = []  # the futures of prepare (kept until the run ends, so they run)
        self._warm_up = []  # each worker imports what the units need (when not forked with them)
        self._waiting = []  # what later() and prepare() submit once the cluster is up
        # a local cluster's workers see this process's folders: each caches and writes its units'
        # results; a running scheduler's may not, so the results come back to be written here
        self.writes_where_computed = scheduler is None
        if scheduler is not None:
            from distributed import Client

            try:
                self._client = Client(scheduler)  # the connect timeout of the Dask config (30 s by default)
            except (OSError, TimeoutError, ValueError) as error:
                raise InputError("scheduler", f"cannot connect to the Dask scheduler at {scheduler}: {error}") from None
            self.description = {"mode": "dask-scheduler", "scheduler": str(scheduler), "workers": None}
            self._warm_up_workers()
        else:
            # units_in_client: the units this process computed while the cluster started (run)
            self.description = {"mode": "dask-local-cluster", "workers": int(workers), "units_in_client": 0}
            start_forkserver()  # first: it imports the units' modules in its own process meanwhile
            # the cluster starts (its forkserver importing the units' modules, its workers forked)
            # in a thread of its own, while this process goes on (hashing the inputs); the first
            # use of the client waits for it
            self._starting = threading.Thread(target=self._start_local, args=(int(workers),),
                                              name="synergysim-dask-start", daemon=True)
            self._starting.start()
            # and this process imports what its own stages will need (the activations, the model, the
            # analyses) meanwhile, rather than between the parallel stages, beside the workers' model
            # build; not the searches' compiled loops, which only the workers run
            threading.Thread(target=import_unit_modules, args=(CLIENT_MODULES,), name="synergysim-imports",
                             daemon=True).start()

    def _start_local(self, workers: int):
        try:
            import dask
            from distributed import Client, LocalCluster

            # the workers are forked from a server that has imported the units' modules (start_forkserver)
            with dask.config.set({**LOCAL_CLUSTER_CONFIG, "distributed.worker.multiprocessing-method": "forkserver"}):
                # silence_logs: distributed's own warnings (a nanny killing a worker at shutdown) stay
                # off stderr; a lost worker is still a failure row (KilledWorker, below)
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                             host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
            self._client = Client(self._cluster)
            from synergysim.study.worker_plugins import ParseThreads

            self._client.register_plugin(ParseThreads(max(1, (os.cpu_count() or 1) // workers)))
        except BaseException as error:  # raised where the client is first used
            self._start_error = error

    def _still_starting(self) -> bool:
        """Whether a local cluster is still starting (its thread running)."""
        return self._starting is not None and self._starting.is_alive()

    def _when_up(self, action):
        """``action()`` now if the cluster is up, else once it is (in the order asked, before the
        next units are submitted: :meth:`_submit_waiting`)."""
        self._waiting.append(action)
        if not self._still_starting():
            self._submit_waiting()

    def _submit_waiting(self):
        """Submit what :meth:`later` and :meth:`prepare` were asked for so far (waiting for the cluster to be up)."""
        self.client
        while self._waiting:
            self._waiting.pop(0)()

    @property
    def client(self):
        """The Dask client (waiting for a local cluster to have started)."""
        if self._starting is not None:
            self._starting.join()
            if self._start_error is not None:
                raise self._start_error
        return self._client

    def _warm_up_workers(self):
        """Have each worker of a running scheduler import what the units need now, while this
        process hashes the inputs (a local cluster's are forked with them imported)."""
        try:
            for address in self.client.scheduler_info()["workers"]:
                self._warm_up.append(self.client.submit(import_unit_modules, workers=[address], pure=False))
        except (OSError, TimeoutError):  # a scheduler that cannot be asked only costs the first units the imports
            pass

    def run(self, function, calls):
        from concurrent.futures import CancelledError

        from distributed import as_completed
        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker

        calls = list(calls)
        # while a local cluster starts (its workers forked and connecting), this process computes
        # the first units itself, as a worker would (they cache and write where they run)
        while calls and self._still_starting():
            unit_id, args = calls.pop(0)
            self.description["units_in_client"] += 1
            yield unit_id, function(*args)
        self._submit_waiting()  # ahead of the units
        futures = {}
        for unit_id, args in calls:
            futures[self.client.submit(function, *args, pure=False)] = unit_id
        for future in as_completed(futures):
            try:
                value = future.result()
            except (KilledWorker, CancelledError, CommClosedError) as error:  # a worker lost (killed, out of
                # memory, its connection closed): the unit failed, the run goes on. The unit's own exception (a
                # bug) is re-raised by result() and stops the run.
                value = {"failure": {"stage": "worker", "reason": f"{type(error).__name__}: {error}"}}
            yield futures[future], value

    def prepare(self, function, *args):
        """Run ``function(*args)`` once on every worker, ahead of the units it has not started
        (e.g. build the model a later stage's units need, during an earlier stage). Its result is
        not used: a failure is the units' to report (they call the same function). An argument
        that is the result of :meth:`later` is passed as its value, sent from the worker that
        computed it (``function`` then runs once that is done). While a local cluster starts, it
        is submitted once the cluster is up (without waiting for it here)."""
        def submit():
            values = tuple(arg._future if isinstance(arg, Submitted) else arg for arg in args)
            try:
                addresses = list(self.client.scheduler_info()["workers"])
            except (OSError, TimeoutError):  # a scheduler that cannot be asked: the units build it
                return
            for address in addresses:
                self._prepared.append(self.client.submit(function, *values, workers=[address], allow_other_workers=False,
                                                         pure=False, priority=1))

        self._when_up(submit)

    def wait_prepared(self):
        """Wait until what :meth:`prepare` submitted has run on every worker (before the units
        that need it are submitted: a worker would otherwise start one and build its own). A
        worker lost meanwhile is not waited for (its units build what they need)."""
        from distributed import wait

        self._submit_waiting()
        if self._prepared:
            try:
                wait(self._prepared)
            except (OSError, TimeoutError):  # a scheduler gone: the units say so
                pass

    def later(self, function, *args) -> Submitted:
        """``function(*args)`` on a worker, ahead of the units submitted after it (e.g. an analysis
        that needs only what is known before a stage, run beside the stage's units); its result
        is asked for with :meth:`Submitted.result`. While a local cluster starts, it is submitted
        once the cluster is up (without waiting for it here)."""
        item = Submitted(self, function, args)

        def submit():
            item._future = self.client.submit(function, *args, pure=False, priority=1)

        self._when_up(submit)
        return item

    def close(self, *, wait: bool = True):
        """Disconnect (and stop a local cluster). ``wait=False``: in a thread of its own, while
        this process writes the outputs (a cluster's shutdown is mostly waiting, 1-2 s);
        :meth:`join` waits for it. The description's worker count is taken first, in any case."""
        if self._closing is not None:
            if wait:
                self.join()
            return
        if self.description.get("workers") is None and self._client is not None:
            try:  # the workers that were there at the end of the run
                self.description["workers"] = len(self.client.nthreads())
            except (OSError, TimeoutError):  # a scheduler gone: the count stays unknown
                pass
        self._prepared.clear()
        self._closing = threading.Thread(target=self._shut_down, name="synergysim-dask-close", daemon=True)
        self._closing.start()
        if wait:
            self.join()

    def _shut_down(self):
        if self._starting is not None:
            self._starting.join()
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def join(self):
        """Wait until :meth:`close` has disconnected (and stopped the local cluster)."""
        if self._closing is not None:
            self._closing.join()


#: The Dask settings of a local cluster: the workers' statistical profiler costs about 20 % of a
#: unit's time (the GA is pure Python); the periodic checks of every server (the event loop's tick
#: every 20 ms, the system monitor every 0.5 s, the memory monitor every 0.1 s) cost this process
#: (the scheduler and nannies run here) about 35 ms a second and each worker 16 ms, idle; about 8
#: and 3 ms with these.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "10s",
    "distributed.worker.memory.monitor-interval": "500ms",
}

#: The modules the units run (readers, EMG, the figures' data, the model and OpenSim, the searches
#: and their compiled loops).
UNIT_MODULES = ("synergysim.study.stages", "synergysim.io", "synergysim.emg.trials", "synergysim.emg.activations",
                "synergysim.report.figure_data", "synergysim.protocol", "synergysim.protocol._kernels",
                "synergysim.evolve", "sklearn.cluster")


#: What the main process of a local cluster imports while the cluster starts: the units' modules
#: but the searches' compiled loops (numba's import and their load, about 0.6 s of CPU while the
#: cores are busy starting the cluster; the trial units run on the workers).
CLIENT_MODULES = tuple(name for name in UNIT_MODULES if name != "synergysim.protocol._kernels")


def import_unit_modules(names=UNIT_MODULES) -> None:
    """Import ``names`` (:data:`UNIT_MODULES`): a worker's first units would otherwise pay about 2 s of imports."""
    import importlib

    for name in names:
        importlib.import_module(name)


def start_forkserver() -> None:
    """Start this process's multiprocessing forkserver (if not yet running) with Dask's and the
    units' modules preloaded, so that a local cluster's workers, forked from it, start with them
    imported (about 2 s of CPU each otherwise). The server imports them in its own process, while
    this one goes on (here, Dask is not imported yet); the first worker's fork waits for them.
    The cluster's nannies use it with the Dask configuration
    ``distributed.worker.multiprocessing-method = "forkserver"``."""
    import multiprocessing
    import multiprocessing.forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(["distributed", "numpy", "pandas", *UNIT_MODULES])
    multiprocessing.forkserver.ensure_running()


def writes_where_computed(executor, cache) -> bool:
    """Whether units are cached and their files written by the process that computed them: a
    folder cache (not a run without an output folder) and an executor whose workers see it."""
    return bool(getattr(executor, "writes_where_computed", False)) and type(cache) is UnitCache


def make_executor(workers, scheduler):
    if workers is not None and scheduler is not None:
        raise InputError("workers", "give either a number of workers (a local cluster) or a scheduler address (an existing one), not both")
    if workers is None and scheduler is None:
        return SerialExecutor()
    if workers is not None and int(workers) < 1:
        raise InputError("workers", f"must be at least 1, got {workers}")
    return DaskExecutor(workers=workers, scheduler=scheduler)


def run_units(kind, units, function, *, executor, cache, progress, counts, group_of=None, group_function=None,
              keep=None, before=None):
    """Run ``units`` (list of (unit_id, key, args)); cached ones are reused, the rest computed and
    cached as each finishes. Returns unit_id -> result, or ``keep(unit_id, result)`` (what the
    run holds of each unit, e.g. without what it has written out; the cache has the whole result).

    With ``group_of`` (unit_id -> group), the pending units of a group are computed in one call
    ``group_function(list of args) -> list of results`` (e.g. a recording's trials, their searches
    batched); each unit is still cached on its own, so a resumed run redoes only unfinished units.

    With a folder cache and an executor whose workers see it (``writes_where_computed``), each
    result is cached and kept where it was computed (:class:`UnitSink`), so ``function``,
    ``group_function`` and ``keep`` must be picklable (module-level functions or their instances).

    ``before(n)``: called with the number of units to compute, after the cached ones are found and
    before any is submitted (e.g. to start work that runs beside them only when there are some).
    """
    results = {}
    pending = []
    progress.stage(kind, len(units))
    for unit_id, key, args in units:
        value = _cached(cache, kind, key, unit_id, progress, counts)
        if value is UnitCache.MISSING:
            pending.append((unit_id, key, args))
        else:
            results[unit_id] = value if keep is None else keep(unit_id, value)
            counts[kind]["cached"] += 1
            progress.advance(kind, unit_id, "cached")
    if before is not None:
        before(len(pending))
    keys = {unit_id: key for unit_id, key, _ in pending}
    sink = UnitSink(kind, str(cache.root), cache.unit_version, keep) if writes_where_computed(executor, cache) else None
    if group_of is None:
        if sink is None:
            calls = [(unit_id, args) for unit_id, _, args in pending]
            done = ({unit_id: value} for unit_id, value in executor.run(function, calls))
        else:
            calls = [(unit_id, (function, sink, unit_id, key, args)) for unit_id, key, args in pending]
            done = ({unit_id: value} for unit_id, value in executor.run(sunk_unit, calls))
    else:
        groups: dict = {}
        for unit_id, key, args in pending:
            groups.setdefault(group_of(unit_id), []).append((unit_id, key, args))
        members = {group: [unit_id for unit_id, _, _ in items] for group, items in groups.items()}
        if sink is None:
            calls = [(group, ([args for _, _, args in items],)) for group, items in groups.items()]
            done = (group_results(members[group], value) for group, value in executor.run(group_function, calls))
        else:
            calls = [(group, (group_function, sink, [(unit_id, key) for unit_id, key, _ in items],
                              [args for _, _, args in items])) for group, items in groups.items()]
            done = (group_results(members[group], value) for group, value in executor.run(sunk_group, calls))
    for values in done:
        for unit_id, value in values.items():
            counts[kind]["computed"] += 1
            if sink is not None:  # cached and kept where it was computed (or a lost worker's failure)
                results[unit_id] = value
            else:
                if "failure" not in value:
                    cache.put(kind, keys[unit_id], value, unit=unit_id)
                results[unit_id] = value if keep is None else keep(unit_id, value)
            if "failure" not in value:
                seconds = value.get("seconds")
                progress.advance(kind, unit_id, "computed" if seconds is None else f"computed ({seconds:.2f} s)")
            else:
                progress.advance(kind, unit_id, f"failed ({value['failure']['reason']})")
    return results


def group_results(unit_ids, value) -> dict:
    """unit_id -> result of a group's call: its list of results, or the group's failure (a worker
    lost) for each of its units."""
    if isinstance(value, dict) and "failure" in value:
        return {unit_id: value for unit_id in unit_ids}
    return dict(zip(unit_ids, value))


def study_unit(kind, key, compute, *, cache, progress, counts):
    """One study-level unit (computed in this process): the cached value, or ``compute()`` cached."""
    progress.stage(kind, 1)
    value = _cached(cache, kind, key, "study", progress, counts)
    status = "cached"
    if value is UnitCache.MISSING:
        value = compute()
        cache.put(kind, key, value, unit="study")
        status = "computed"
    counts[kind][status] += 1
    progress.advance(kind, "study", status)
    return value


def _cached(cache, kind, key, unit_id, progress, counts):
    """The cached result of a unit, or MISSING; an entry the cache could not use (damaged, another
    unit's, older units') is a warning and counted as ``rejected`` in the run's cache counts
    (provenance), and the unit is computed again."""
    seen = len(cache.rejected)
    value = cache.get(kind, key, unit=unit_id)
    for _, _, reason in cache.rejected[seen:]:
        progress.warn(f"{kind} {unit_id}: the cache entry was not used, computed again: {reason}")
        counts[kind]["rejected"] = counts[kind].get("rejected", 0) + 1
    return value
