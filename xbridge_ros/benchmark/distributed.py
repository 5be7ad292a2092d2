"""Spreading a benchmark's (experiment, model) pairs over Dask (optional: dask.distributed,
``pip install 'xbridge_ros[fit]'``). Each task resolves its model by name on the worker and
runs one experiment; the results are the same as in process (the models are deterministic).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .errors import BenchmarkError

CONNECT_TIMEOUT_S = 10.0


def connect(scheduler: str | None, n_workers: int = 2,
            timeout_s: float = CONNECT_TIMEOUT_S) -> tuple[Any, Callable[[], None]]:
    """(client, close): a client of ``scheduler`` or of a new LocalCluster of n_workers."""
    try:
        import distributed
    except ImportError:
        raise BenchmarkError("--scheduler/--dask need dask.distributed: pip install "
                             "'xbridge_ros[fit]'") from None
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise BenchmarkError(f"the Dask scheduler at {scheduler} does not answer within "
                                 f"{timeout_s:g} s ({type(exc).__name__})") from None
        except ValueError as exc:
            raise BenchmarkError(f"--scheduler {scheduler!r}: {exc}") from None
        return client, client.close
    if n_workers < 1:
        raise BenchmarkError(f"--dask {n_workers}: need at least one worker")
    cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                       processes=True, dashboard_address=":0",
                                       silence_logs=40)
    client = distributed.Client(cluster)

    def close() -> None:
        client.close()
        cluster.close()

    return client, close
