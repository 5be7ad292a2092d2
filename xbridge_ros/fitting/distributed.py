"""Evaluating populations on a Dask cluster (optional: ``pip install .[fit]``).

:class:`DaskEvaluator` sends one task per chunk of a population (each task one
:class:`~xbridge_ros.core.model.HalfSarcomereBatch` run, :func:`evaluate_chunk`), the same
chunks the in-process evaluator runs, so the residuals -- and with the same seed the whole
fit -- are identical to the in-process run. The objective is sent to every worker once.

By default a ``LocalCluster`` of worker processes on this machine is started (and shut
down by :meth:`DaskEvaluator.close`); given a scheduler address (``tcp://host:8786``) an
existing cluster is used, whose workers must have the same xbridge_ros installed. A
scheduler that does not answer within ``timeout_s`` raises one :class:`FitError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import FitError
from .objective import Objective, chunks, evaluate_chunk

#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise FitError("the Dask path needs dask.distributed: pip install "
                       "'xbridge_ros[fit]' (or 'dask[distributed]')") from None
    return distributed


def connect(scheduler: str | None, n_workers: int = 2,
            timeout_s: float = CONNECT_TIMEOUT_S) -> tuple[Any, Any]:
    """(client, close function): a client of ``scheduler``, or of a new LocalCluster of
    ``n_workers`` single-threaded worker processes (closed by the close function)."""
    distributed = _import_distributed()
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=timeout_s)
        except (OSError, TimeoutError) as exc:
            raise FitError(f"the Dask scheduler at {scheduler} does not answer within "
                           f"{timeout_s:g} s ({type(exc).__name__}); start it, or drop "
                           "--scheduler to use a local cluster") from None
        except ValueError as exc:
            raise FitError(f"--scheduler {scheduler!r}: {exc}") from None
        return client, client.close
    if n_workers < 1:
        raise FitError(f"local cluster: n_workers={n_workers!r} must be >= 1")
    cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                       processes=True, dashboard_address=":0",
                                       silence_logs=40)
    client = distributed.Client(cluster)

    def close() -> None:
        try:
            client.close()
        finally:
            cluster.close()

    return client, close


class DaskEvaluator:
    """Population evaluator on Dask; a context manager (closes the cluster it started)."""

    def __init__(self, objective: Objective, scheduler: str | None = None,
                 n_workers: int = 2, chunk_size: int | None = None,
                 timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        self.objective = objective
        self.chunk_size = chunk_size or objective.spec.global_options.chunk_size
        self.client, self._close = connect(scheduler, n_workers, timeout_s)
        self.description = (f"dask scheduler {scheduler}" if scheduler else
                            f"dask LocalCluster, {n_workers} worker process(es)")
        self._remote = self.client.scatter(objective, broadcast=True)

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        futures = [self.client.submit(evaluate_chunk, self._remote, Z[s], pure=False)
                   for s in chunks(Z.shape[0], self.chunk_size)]
        parts = self.client.gather(futures)
        self.objective.n_evaluations += Z.shape[0]
        return np.concatenate(parts)

    def close(self) -> None:
        """Close the client, and the local cluster if this evaluator started it."""
        self._close()

    def __enter__(self) -> DaskEvaluator:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
