"""Fixtures for the dataset tests: the stand-in simulator module and a 2-worker LocalCluster."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
# The stand-in simulator and sweep tasks are imported by name ('softkoop_standin:make'), in this
# process, in CLI subprocesses and on Dask workers (spawned workers inherit sys.path).
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


@pytest.fixture(scope="session")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
