"""Where the jobs of a campaign run: this process, a local process pool or a Dask cluster.

Every engine is a context manager (entered before the first job: a scheduler that cannot be
reached is reported then, before any run) whose :meth:`run` yields one
:class:`~sitl.campaign.jobs.Outcome` per job, in the order the jobs finish. A job that the
engine loses (a worker process killed, a Dask worker lost too often) comes back as a failed
outcome; the others go on.

- :class:`InProcess`: the jobs one after the other in this process (``--workers 1``).
- :class:`LocalPool`: ``concurrent.futures.ProcessPoolExecutor`` with K worker processes,
  forked from a fork server that has imported the simulator once.
- :class:`DaskCluster`: ``dask.distributed.Client`` on a running scheduler
  (``--scheduler tcp://HOST:PORT``); dask is imported only here, only then. Its workers need
  this project installed (the same version); they need neither the mission files nor the
  output folder.
"""

from __future__ import annotations

import multiprocessing
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from types import TracebackType
from typing import Any, Protocol, Self

from sitl.campaign.jobs import Job, Outcome, failed, run_job


class EngineError(Exception):
    """An engine that cannot start (exit 2 before any run); the message names the flag."""


class Engine(Protocol):
    """What :func:`sitl.campaign.sweep.run_sweep` needs of an engine."""

    description: str

    def __enter__(self) -> Self: ...

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None: ...

    def run(self, jobs: Sequence[Job]) -> Iterator[Outcome]: ...


class _NoResources:
    """An engine that holds nothing between campaigns (its ``with`` block does nothing)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None


def outcome_of(fut: Any, job: Job) -> Outcome:
    """A finished future's outcome; the engine's own failure becomes the run's."""
    try:
        return fut.result()
    except Exception as e:
        return failed(job.run_id, e)


class InProcess(_NoResources):
    """The jobs one after the other in this process."""

    description = "this process"

    def run(self, jobs: Sequence[Job]) -> Iterator[Outcome]:
        for job in jobs:
            yield run_job(job)


def pool_context() -> multiprocessing.context.BaseContext:
    """A fork server where there is one (workers forked from a process that imported the
    simulator once, never from this possibly threaded one), else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["sitl.campaign.jobs"])
        return ctx
    return multiprocessing.get_context("spawn")


class LocalPool(_NoResources):
    """``workers`` local worker processes (``concurrent.futures.ProcessPoolExecutor``)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise EngineError(f"--workers {workers}: must be at least 1")
        self.workers = workers
        self.description = f"{workers} local worker process{'es' * (workers > 1)}"

    def run(self, jobs: Sequence[Job]) -> Iterator[Outcome]:
        if not jobs:
            return
        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(jobs)),
                                   mp_context=pool_context())
        try:
            futures: dict[Future[Outcome], Job] = {pool.submit(run_job, j): j for j in jobs}
            for fut in as_completed(futures):
                yield outcome_of(fut, futures[fut])
        except BaseException:  # interrupted, or the consumer stopped early
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


class DaskCluster:
    """The jobs on the workers of a Dask scheduler at ``address`` (``tcp://HOST:PORT``)."""

    def __init__(self, address: str) -> None:
        self.address = address
        self.description = f"Dask scheduler {address}"
        self._client: Any = None

    def __enter__(self) -> DaskCluster:
        try:
            from distributed import Client
        except ImportError as e:
            raise EngineError(f"--scheduler {self.address}: needs dask.distributed "
                              f"(pip install distributed): {e}") from None
        try:
            self._client = Client(self.address, set_as_default=False)
        except (OSError, TimeoutError) as e:
            raise EngineError(f"--scheduler {self.address}: cannot connect ({e})") from None
        n = len(self._client.scheduler_info().get("workers", {}))
        self.description = f"Dask scheduler {self.address} ({n} workers now)"
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def run(self, jobs: Sequence[Job]) -> Iterator[Outcome]:
        if self._client is None:
            raise RuntimeError("DaskCluster.run outside its with block")
        from distributed import as_completed as completed

        tag = uuid.uuid4().hex[:8]  # a key is unique per submission, readable on the dashboard
        futures = {self._client.submit(run_job, j, key=f"medusa-run-{j.run_id}-{tag}",
                                       pure=False): j for j in jobs}
        try:
            for fut in completed(list(futures), loop=self._client.loop):
                out = outcome_of(fut, futures[fut])
                fut.release()
                yield out
        except BaseException:
            self._client.cancel(list(futures))
            raise
