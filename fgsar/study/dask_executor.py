"""Dask distributed executor for :mod:`fgsar.study.montecarlo` (optional: ``pip install fgsar[dask]``)."""

from __future__ import annotations

from fgsar.errors import FgsarError


def map_tasks(func, tasks, address):
    """Run ``func`` on every task on a Dask cluster, yielding results as they finish.

    ``address`` is a scheduler address (``tcp://host:port``) or ``"local"`` for a
    ``LocalCluster`` on this machine (one single-threaded worker per core: the
    estimators are single-threaded, and GTSAM and NumPy release no GIL to share).
    The run files are written by the workers into the study directory, which must
    be shared with them (a local or network file system).
    """
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise FgsarError("--dask: the Dask executor needs the 'distributed' package (pip install 'fgsar[dask]')") from None
    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout=30)
            except OSError as exc:
                raise FgsarError(f"--dask: cannot reach the Dask scheduler at {address} ({exc})") from None
        with client:
            futures = client.map(func, tasks, pure=False)
            for fut in as_completed(futures):
                yield fut.result()
    finally:
        if cluster is not None:
            cluster.close()
