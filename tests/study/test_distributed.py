"""The same tables whether the units run serially in-process, on a Dask cluster, or in threads;
with ``--workers N`` (a local cluster) the workers cache their units and write their files where
they run (:class:`synergysim.study.executors.UnitSink`), so the client receives rows and paths.

Robust on a loaded 2-core machine: the cluster gets generous start-up and connection timeouts
(its start, not its speed, is what may be slow), its workers have no profiler, and a run that
lost units says which and why before the tables are compared.
"""

from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor

import distributed  # noqa: F401  (its configuration defaults loaded before any dask.config.set below: a
# set block that creates the "distributed" keys deletes them all on exit, the defaults that an import
# of distributed inside it, e.g. by a local cluster's start, merged in included)
import numpy as np
import pandas as pd

from synergysim import run_study
from synergysim.study import executors, stages
from synergysim.study.store import UnitCache
from synergysim.report import read_tables
from synergysim.report.figure_data import read_npz

#: Dask settings of the test cluster: patient connections (a spawned worker importing distributed
#: can take 10+ s on a busy machine), no statistical profiler (CPU the units need).
CLUSTER_CONFIG = {"distributed.comm.timeouts.connect": "120s", "distributed.comm.timeouts.tcp": "120s",
                  "distributed.worker.profile.enabled": False}


def test_local_cluster_gives_the_serial_tables(small_study, test_config, serial_run, tmp_path):
    import dask
    from distributed import LocalCluster

    from distributed import Client

    with dask.config.set(CLUSTER_CONFIG), LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        with Client(cluster) as client:
            assert set(client.run(_count_surfaces).values()) == {0}
            result = run_study(small_study[0], test_config, out=tmp_path / "out", scheduler=cluster.scheduler_address,
                               progress="none")
            built = client.run(_count_surfaces)
    # the trial units' fast torque evaluator was built on one worker and sent to the other
    assert sorted(built.values()) == [0, 1]
    assert result.tables["failures"].empty, result.tables["failures"].to_dict("records")
    assert result.provenance["execution"]["mode"] == "dask-scheduler"
    assert result.provenance["execution"]["workers"] == 2
    serial = read_tables(serial_run[1])
    distributed = read_tables(tmp_path / "out")
    assert sorted(serial) == sorted(distributed)
    for name in serial:
        pd.testing.assert_frame_equal(distributed[name], serial[name], check_exact=True, obj=name)


def test_trial_units_in_threads_of_one_process_give_the_serial_rows(serial_run):
    """Units running at once in the threads of one worker (a ``dask worker --nthreads 3``) do not
    share an OpenSim model (one mutable State each), so every row is the serial run's."""
    result, _ = serial_run
    config = result.config
    activations = result.tables["activations"]
    payloads = []
    for (rel, trial), group in activations.groupby(["recording", "trial"], sort=True):
        first = group.iloc[0]
        payloads.append({"recording": rel, "subject": first["subject"], "knee_angle_deg": float(first["knee_angle_deg"]),
                         "position": first["position"], "trial": int(trial),
                         "activations": {str(m): float(a) for m, a in zip(group["muscle"], group["activation"])}})
    trial_config = {k: config[k] for k in ("model", "torque", "evolve")}
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # switch threads often (with a shared model this fails the units)
    try:
        with ThreadPoolExecutor(max_workers=3) as pool:
            units = list(pool.map(lambda payload: stages.trial_unit(payload, trial_config), payloads))
    finally:
        sys.setswitchinterval(interval)
    assert all("failure" not in unit for unit in units), [unit.get("failure") for unit in units]
    for name, keys in (("torques", ["recording", "trial", "method"]), ("torque_muscles", ["recording", "trial", "muscle"]),
                       ("comparison", ["recording", "trial", "run"])):
        threaded = pd.DataFrame([row for unit in units for row in unit[name]]).sort_values(keys, kind="mergesort")
        serial = result.tables[name]
        pd.testing.assert_frame_equal(threaded.reset_index(drop=True)[list(serial.columns)], serial,
                                      check_exact=True, check_dtype=False, obj=name)


def test_local_workers_cache_and_write_their_units_and_give_the_serial_folder(small_study, test_config, serial_run,
                                                                             tmp_path, monkeypatch):
    import dask

    written_here = []  # the unit kinds this (the client) process cached
    original_put = UnitCache.put

    def put(self, kind, key, value, *, unit=None):
        written_here.append(kind)
        return original_put(self, kind, key, value, unit=unit)

    monkeypatch.setattr(UnitCache, "put", put)
    out = tmp_path / "out"
    with dask.config.set(CLUSTER_CONFIG):
        result = run_study(small_study[0], test_config, out=out, workers=2, progress="none")
    assert result.tables["failures"].empty, result.tables["failures"].to_dict("records")
    execution = result.provenance["execution"]
    assert {k: v for k, v in execution.items() if k != "units_in_client"} == {"mode": "dask-local-cluster", "workers": 2}
    # the trial units were cached by the workers, the recording units by the workers except those
    # this process computed while the cluster started, the study-level units here
    assert "trial" not in written_here
    assert written_here.count("recording") == execution["units_in_client"]
    assert {"activations", "analyses"} <= set(written_here)
    serial_out = serial_run[1]
    for kind, count in (("recording", 4), ("trial", 12)):
        assert UnitCache(out / "cache").keys(kind) == UnitCache(serial_out / "cache").keys(kind)
        assert len(UnitCache(out / "cache").keys(kind)) == count
    # the unit outputs the workers wrote are the serial run's: the OpenSim files byte for byte, the
    # localisation figures' data array for array (an .npz holds its write time)
    for folder in ("opensim", "figures/localisation"):
        names = sorted(p.name for p in (serial_out / folder).iterdir())
        assert names and names == sorted(p.name for p in (out / folder).iterdir())
        for name in names:
            if folder == "opensim":
                assert (out / folder / name).read_bytes() == (serial_out / folder / name).read_bytes(), name
                continue
            ours, theirs = read_npz(out / folder / name), read_npz(serial_out / folder / name)
            assert sorted(ours) == sorted(theirs), name
            for key in ours:
                np.testing.assert_array_equal(ours[key], theirs[key], err_msg=f"{name} {key}")
    serial, distributed = read_tables(serial_out), read_tables(out)
    assert sorted(serial) == sorted(distributed)
    for name in serial:
        pd.testing.assert_frame_equal(distributed[name], serial[name], check_exact=True, obj=name)
    # the run holds paths, not the files' bytes
    assert all(not isinstance(data, bytes) for data in result.extras["opensim_files"].values())

    # resumed serially, every unit the workers cached is reused and nothing is computed again
    resumed = run_study(small_study[0], test_config, out=out, resume=True, progress="none")
    assert all(kind["computed"] == 0 for kind in resumed.provenance["cache"].values()), resumed.provenance["cache"]
    for name in serial:
        pd.testing.assert_frame_equal(read_tables(out)[name], serial[name], check_exact=True, obj=name)


def test_results_come_back_whole_where_the_workers_may_not_see_the_folder(tmp_path):
    """A running scheduler's workers may not see the output folder; a run without a folder has no
    folder cache: in both the client caches and writes (no sink)."""

    class Remote:
        writes_where_computed = False

    assert executors.writes_where_computed(executors.SerialExecutor(), UnitCache(tmp_path / "cache"))
    assert not executors.writes_where_computed(Remote(), UnitCache(tmp_path / "cache"))
    assert not executors.writes_where_computed(executors.SerialExecutor(), executors.MemoryCache())


def _pid_and_square(x: int, pause_s: float) -> tuple[int, int]:
    """A unit of the executor test: which process computed it, and its answer."""
    import os
    import time

    time.sleep(pause_s)
    return os.getpid(), x * x


def test_a_starting_local_cluster_leaves_the_first_units_to_this_process_and_later_work_to_a_worker():
    """While a local cluster starts, the client computes the first units itself (the same answers,
    counted in ``units_in_client``) and ``later`` does not wait for the cluster: its work is
    submitted once the cluster is up, ahead of the units, and computed on a worker."""
    import os

    import dask

    with dask.config.set(CLUSTER_CONFIG):
        executor = executors.make_executor(2, None)
        try:
            beside = executor.later(_pid_and_square, 7, 0.0)
            assert executor._still_starting()  # later() did not wait for the cluster (it takes seconds to start)
            results = dict(executor.run(_pid_and_square, [(x, (x, 0.2)) for x in range(40)]))
            here = [x for x, (pid, _) in results.items() if pid == os.getpid()]
            assert {x: square for x, (_, square) in results.items()} == {x: x * x for x in range(40)}
            assert executor.description["units_in_client"] == len(here) >= 1
            assert here == list(range(len(here)))  # the first ones, in order, while the cluster started
            assert len(here) < 40, "the cluster never came up"
            pid, square = beside.result()
            assert square == 49 and pid != os.getpid()
        finally:
            executor.close()


def _parse_threads() -> int:
    import pandas as pd

    return pd.get_option("mode.max_threads")


def test_local_workers_parse_on_their_share_of_the_cores():
    """pandas splits a CSV parse over every core by default; each of a local cluster's N workers
    gets cpu_count // N threads (at least 1), this process keeps pandas' default."""
    import os

    import dask

    default = _parse_threads()
    with dask.config.set(CLUSTER_CONFIG):
        executor = executors.make_executor(2, None)
        try:
            threads = executor.client.run(_parse_threads)
        finally:
            executor.close()
    assert sorted(threads.values()) == [max(1, (os.cpu_count() or 1) // 2)] * 2
    assert _parse_threads() == default


def test_a_worker_sent_the_evaluator_another_built_uses_its_tables_and_builds_none(monkeypatch):
    """The trial units' fast torque evaluator is built once, on one worker, and sent to the others
    (pickled by Dask: its tables, and a model without its OpenSim objects): a worker that receives
    it builds no evaluator of its own, and its torques are the builder's to the last bit."""
    import pickle
    import threading

    from synergysim.protocol import fast
    from synergysim.study import pipeline
    from synergysim.study.config import as_config

    options = as_config(None)["model"]
    built = pipeline._model_surface(options)  # on this thread's model
    sent = pickle.loads(pickle.dumps(built))
    constructed = []
    plain_init = fast.TorqueSurface.__init__

    def counting_init(self, *args, **kwargs):
        constructed.append(self)
        plain_init(self, *args, **kwargs)

    monkeypatch.setattr(fast.TorqueSurface, "__init__", counting_init)
    angles = np.array([5.0, 37.5, 60.0, 88.25])
    patterns = np.random.default_rng(5).uniform(0.0, 1.0, (4, len(built.channels)))
    seen = {}

    def worker_thread():  # another thread: a model of its own (stages.knee_model is per thread)
        pipeline._warm_model(options, sent)
        model = stages.knee_model(options)
        seen.update(model=model, surface=fast.torque_surface(model))
        seen["torques"] = seen["surface"].muscle_torque(angles, patterns)

    thread = threading.Thread(target=worker_thread)
    thread.start()
    thread.join()
    assert constructed == []
    assert seen["surface"] is sent and sent.model is seen["model"] and seen["model"] is not built.model
    np.testing.assert_array_equal(seen["torques"], built.muscle_torque(angles, patterns))


def test_the_features_at_the_cutoff_read_back_by_workers_are_the_clients(serial_run, tmp_path):
    """With workers, each recording's features at the study's cut-off are read back from the unit
    cache by the workers, a share each: the same activities as this process reading them, in the
    study's order; an entry gone from the cache stops the run naming its recording."""
    import shutil

    from synergysim.emg.activations import features_at_cutoff
    from synergysim.errors import InputError
    from synergysim.study import pipeline

    result, out = serial_run
    cache = UnitCache(tmp_path / "cache")
    shutil.copytree(out / "cache", cache.root)
    full, keys = [], {}
    for key in sorted(cache.keys("recording")):
        for part in cache.peek("recording", key)["recordings"]:
            full.append(part["activity"])
            keys[part["id"]] = key
    assert len(full) == 4 and all(activity.curves for activity in full)
    cutoff = float(result.extras["cutoff_hz"])
    light = [stages.light_activity(activity) for activity in reversed(full)]
    read = pipeline._activities_at_cutoff(light, cutoff, keys, executor=executors.SerialExecutor(), cache=cache)
    expected = [features_at_cutoff(activity, cutoff) for activity in reversed(full)]
    assert [a.rid for a in read] == [a.rid for a in expected]
    for ours, theirs in zip(read, expected):
        assert ours.features == theirs.features and ours.curves == {} and len(ours.features) > 0
    gone = light[2].rid
    (cache.root / "recording" / f"{keys[gone]}.npz").unlink()
    try:
        pipeline._activities_at_cutoff(light, cutoff, keys, executor=executors.SerialExecutor(), cache=cache)
    except InputError as error:
        assert error.source == gone and error.reason == pipeline.GONE_FROM_CACHE
    else:
        raise AssertionError("a recording gone from the cache was not reported")


def _count_surfaces() -> int:
    """On a worker: count the fast torque evaluators built in this process from now on."""
    from synergysim.protocol import fast

    if "counted" not in fast.TorqueSurface.__dict__:
        plain_init = fast.TorqueSurface.__init__

        def counting_init(self, *args, **kwargs):
            fast.TorqueSurface.counted += 1
            plain_init(self, *args, **kwargs)

        fast.TorqueSurface.__init__ = counting_init
        fast.TorqueSurface.counted = 0
    return fast.TorqueSurface.counted


def _this_workers_surface(options: dict) -> tuple[bool, int]:
    """On a worker, in its task thread: whether the trial units' evaluator is its own model's, and
    how many evaluators this process built."""
    from synergysim.protocol import fast

    model = stages.knee_model(options)
    return fast.torque_surface(model).model is model, fast.TorqueSurface.counted


def test_of_two_workers_one_builds_the_evaluator_and_the_other_is_sent_it():
    import dask
    from distributed import wait

    from synergysim.study import pipeline
    from synergysim.study.config import as_config

    options = as_config(None)["model"]
    with dask.config.set(CLUSTER_CONFIG):
        executor = executors.make_executor(2, None)
        try:
            client = executor.client
            client.wait_for_workers(2)
            assert client.run(_count_surfaces) and set(client.run(_count_surfaces).values()) == {0}
            surface = executor.later(pipeline._model_surface, options)
            executor.prepare(pipeline._warm_model, options, surface)
            wait(executor._prepared)
            seen = [client.submit(_this_workers_surface, options, workers=[address], pure=False).result()
                    for address in client.scheduler_info()["workers"]]
        finally:
            executor.close()
    assert all(own for own, _ in seen)
    assert sorted(count for _, count in seen) == [0, 1]  # built once, on one of the two
