"""The same tables whether the units run serially in-process or on a Dask cluster."""

from __future__ import annotations

import pandas as pd

from synergysim import run_study
from synergysim.study.store import read_tables


def test_local_cluster_gives_the_serial_tables(small_study, test_config, serial_run, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        result = run_study(small_study[0], test_config, out=tmp_path / "out", scheduler=cluster.scheduler_address,
                           progress="none")
    assert result.provenance["execution"]["mode"] == "dask-scheduler"
    assert result.provenance["execution"]["workers"] == 2
    serial = read_tables(serial_run[1])
    distributed = read_tables(tmp_path / "out")
    assert sorted(serial) == sorted(distributed)
    for name in serial:
        pd.testing.assert_frame_equal(distributed[name], serial[name], check_exact=True, obj=name)
