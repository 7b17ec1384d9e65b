"""Ways to run many independent points: in this process, in a process pool, or on a dask cluster.

Each executor takes a picklable top-level function and a list of tasks and yields
``(index, result)`` as results arrive, in completion order. A task's own exceptions are
the function's business (see ``evaluate.run_point``); a worker that dies is reported as
a failed result for its task, and the remaining tasks go on.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .errors import UserError

log = logging.getLogger(__name__)

EXECUTORS = ("process", "serial", "dask")
#: one BLAS thread per worker: the pool provides the parallelism
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")


def crashed(task: Any, err: BaseException) -> dict[str, Any]:
    """The result recorded for a task whose worker died or could not run it."""
    return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": "", "elapsed_s": 0.0}


def execute(fn: Callable[[Any], dict], tasks: Sequence[Any], executor: str = "process", jobs: int = 1,
            scheduler: str | None = None) -> Iterator[tuple[int, dict]]:
    """Run ``fn`` on every task with the named executor; yield (task index, result) as they finish."""
    if executor == "serial" or (executor == "process" and (jobs <= 1 or len(tasks) <= 1)):
        yield from _serial(fn, tasks)
    elif executor == "process":
        yield from _process_pool(fn, tasks, jobs)
    elif executor == "dask":
        yield from _dask(fn, tasks, jobs, scheduler)
    else:
        raise UserError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")


def _serial(fn, tasks) -> Iterator[tuple[int, dict]]:
    for i, task in enumerate(tasks):
        yield i, fn(task)


def _process_pool(fn, tasks, jobs: int) -> Iterator[tuple[int, dict]]:
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)
    try:
        futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        orphans: list[int] = []
        not_done = set(futures)
        while not_done:
            done, not_done = wait(not_done, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    yield futures[fut], fut.result()
                except BrokenProcessPool:
                    orphans.append(futures[fut])
        if orphans:
            # a worker died (e.g. a solver crash): rerun each unfinished task alone, so one
            # crasher cannot take the others down with it
            log.warning("a worker died; rerunning %d unfinished point(s) one at a time", len(orphans))
            for i in sorted(orphans):
                yield i, _isolated(fn, tasks[i], ctx)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _isolated(fn, task, ctx) -> dict:
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        try:
            return pool.submit(fn, task).result()
        except BrokenProcessPool as err:
            return crashed(task, err)


def _dask(fn, tasks, jobs: int, scheduler: str | None) -> Iterator[tuple[int, dict]]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise UserError("the dask executor needs dask.distributed, an optional extra: "
                        "pip install .[dask]  (or pip install 'dask[distributed]')") from None
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=max(jobs, 1), threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futures = client.map(fn, list(tasks), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                yield i, fut.result()
            except Exception as err:  # the worker died or could not unpickle the task
                yield i, crashed(tasks[i], err)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
