"""Fixtures for the dataset tests: a 2-worker LocalCluster.

The stand-in simulator and sweep tasks (tests/helpers) are imported by name
('helpers.data_standin:make'): pytest's ``pythonpath`` puts tests/ on sys.path in this process,
Dask's spawned workers inherit sys.path, and CLI subprocesses get it through PYTHONPATH.
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def dask_client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
