"""Dask client for generation and sweeps: an existing scheduler, or a LocalCluster on loopback."""

from __future__ import annotations

import contextlib
import os
from typing import Iterator

__all__ = ["dask_client"]


@contextlib.contextmanager
def dask_client(
    scheduler: str | None = None, *, n_workers: int | None = None, timeout: float = 20.0
) -> Iterator:
    """Yield a ``distributed.Client`` and close what this call opened.

    Parameters
    ----------
    scheduler
        Address of a running scheduler (``tcp://host:8786``); its workers must see the output
        directory. ``None`` starts a LocalCluster of ``n_workers`` single-threaded worker
        processes on 127.0.0.1 without a dashboard.
    n_workers
        LocalCluster size (default: the number of CPUs).
    timeout
        Seconds to wait for ``scheduler`` before raising ``ConnectionError``.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - dask is an optional extra
        raise ImportError(
            "Dask support needs the 'dask' extra: pip install 'softkoop[dask]'"
        ) from exc
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ValueError(
                f"scheduler: expected an address such as 'tcp://10.0.0.5:8786', got {scheduler!r}"
            )
        try:
            client = Client(scheduler, timeout=f"{float(timeout)}s")
        except OSError as exc:
            raise ConnectionError(f"scheduler: cannot connect to {scheduler!r} ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    if n_workers is None:
        n_workers = os.cpu_count() or 1
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise ValueError(f"n_workers: expected a positive integer, got {n_workers!r}")
    cluster = LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    )
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()
