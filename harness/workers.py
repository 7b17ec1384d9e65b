"""Ways to run many independent points: in this process, in a process pool, or on a dask cluster.

Each executor takes a picklable top-level function and a list of tasks and yields
``(index, result)`` as results arrive, in completion order. A task's own exceptions are
the function's business (see ``evaluate.run_point``); a worker that dies is reported as
a failed result for its task, and the remaining tasks go on.

With a time limit, a task still running after ``time_limit_s`` gets :class:`TimeLimitExceeded`
raised inside it (SIGALRM: a plugin stuck in Python code, a sleep, a wait), which its function
reports as its failure; a worker that does not answer within a further grace period (stuck in
C code) is killed, and its task is reported failed. Pool workers watch their parent and exit
when it dies (``kill -9`` of a run leaves no worker behind).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .errors import UserError

log = logging.getLogger(__name__)

#: how a long library call reports progress: ``progress(done, total, note)`` after each step
#: (the command-line's ``harness.cli.progress.Bar`` draws it; the library never prints)
Progress = Callable[[int, int, str], None]

EXECUTORS = ("process", "serial", "dask")
#: one BLAS thread per worker: the pool provides the parallelism
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")
#: the default time limit (s) of one point of a sweep (harness run/bench --time-limit)
DEFAULT_TIME_LIMIT_S = 600.0
#: how often (s) a pool worker checks that its parent is alive
PARENT_POLL_S = 0.5


class TimeLimitExceeded(Exception):
    """A task ran longer than its time limit."""


def _grace(limit: float) -> float:
    """Seconds after the limit before a worker that ignored the alarm is killed."""
    return max(2.0, 0.1 * limit)


def _on_alarm(limit: float, signum, frame) -> None:
    raise TimeLimitExceeded(f"the point ran longer than the time limit of {limit:g} s (--time-limit)")


def limited(fn: Callable[[Any], dict], limit: float | None, task: Any) -> dict:
    """``fn(task)`` with SIGALRM raising :class:`TimeLimitExceeded` in it after ``limit`` s
    (no limit when None, or outside the main thread, where signals cannot be set)."""
    if limit is None or threading.current_thread() is not threading.main_thread():
        return fn(task)
    previous = signal.signal(signal.SIGALRM, functools.partial(_on_alarm, limit))
    signal.setitimer(signal.ITIMER_REAL, limit)
    try:
        return fn(task)
    except TimeLimitExceeded as err:  # raised outside the function's own handler
        return crashed(task, err)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def crashed(task: Any, err: BaseException) -> dict[str, Any]:
    """The result recorded for a task whose worker died or could not run it."""
    return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": "", "elapsed_s": 0.0}


def execute(fn: Callable[[Any], dict], tasks: Sequence[Any], executor: str = "process", jobs: int = 1,
            scheduler: str | None = None, time_limit_s: float | None = None) -> Iterator[tuple[int, dict]]:
    """Run ``fn`` on every task with the named executor; yield (task index, result) as they finish.
    ``time_limit_s``: the longest a task may run (None: no limit; the serial and process executors)."""
    if time_limit_s is not None and not time_limit_s > 0:
        raise UserError(f"the time limit must be > 0 s, not {time_limit_s}")
    if executor == "serial" or (executor == "process" and (jobs <= 1 or len(tasks) <= 1)):
        yield from _serial(fn, tasks, time_limit_s)
    elif executor == "process":
        yield from _process_pool(fn, tasks, jobs, time_limit_s)
    elif executor == "dask":
        yield from _dask(fn, tasks, jobs, scheduler)
    else:
        raise UserError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")


def run_all(fn: Callable[..., Any], tasks: Sequence[tuple], *, jobs: int = 1, progress: Progress | None = None,
            note: str = "") -> list[Any]:
    """``[fn(*task) for task in tasks]`` on the process pool (``jobs`` at once), in task order,
    reporting ``progress(done, total, note)``. A task that raises stops the run: its error is
    raised again here (a UserError as one, anything else as a RuntimeError naming the task)."""
    out: list[Any] = [None] * len(tasks)
    call = functools.partial(_returning, fn)
    for done, (i, res) in enumerate(execute(call, tasks, executor="process", jobs=jobs), 1):
        if not res.get("ok"):
            kind = UserError if res.get("user_error") else RuntimeError
            raise kind(f"{fn.__name__}, task {i + 1} of {len(tasks)}: {res['error']}")
        out[i] = res["value"]
        if progress is not None:
            progress(done, len(tasks), note)
    return out


def _returning(fn: Callable[..., Any], task: tuple) -> dict[str, Any]:
    try:
        return {"ok": True, "value": fn(*task)}
    except Exception as err:  # noqa: BLE001 -- raised again in the parent (run_all)
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "user_error": isinstance(err, UserError)}


def _serial(fn, tasks, limit: float | None) -> Iterator[tuple[int, dict]]:
    for i, task in enumerate(tasks):
        yield i, limited(fn, limit, task)


#: in a pool worker: where it reports (task index, pid) when it starts a task
_STARTS = None


def _init_worker(parent: int, starts) -> None:
    """Pool-worker initializer: keep the start-report queue, and exit at once when the parent
    process is gone (our parent's pid changed: re-parented after kill -9 of the run)."""
    global _STARTS
    _STARTS = starts

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _pool_task(fn: Callable[[Any], dict], limit: float | None, index: int, task: Any) -> dict:
    """In a worker: report the start of task ``index``, then run it under the time limit."""
    if _STARTS is not None:
        _STARTS.put((index, os.getpid()))
    return limited(fn, limit, task)


class _Pool:
    """A spawn-context ProcessPoolExecutor whose workers die with their parent and report when
    they start a task, so that a task still running ``limit`` + grace s after its start (deaf to
    the alarm) has its worker killed; the pool then reports its unfinished futures broken."""

    def __init__(self, jobs: int, ctx, limit: float | None):
        self.starts = ctx.SimpleQueue()
        self.limit = limit
        self.executor = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                                            initargs=(os.getpid(), self.starts))
        self.running: dict[int, tuple[float, int]] = {}  # task index -> (start, worker pid)

    def submit(self, fn, index: int, task: Any):
        return self.executor.submit(_pool_task, fn, self.limit, index, task)

    def police(self, finished: set[int]) -> bool:
        """Note the starts reported; kill the worker of any task past limit + grace. True if it did."""
        while not self.starts.empty():
            index, pid = self.starts.get()
            self.running[index] = (time.monotonic(), pid)
        if self.limit is None:
            return False
        now, killed = time.monotonic(), False
        for index, (t0, pid) in list(self.running.items()):
            if index not in finished and now - t0 > self.limit + _grace(self.limit):
                log.warning("a point ignored the time limit of %g s: killing its worker (pid %d)", self.limit, pid)
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
                del self.running[index]
                killed = True
        return killed

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.starts.close()


def _process_pool(fn, tasks, jobs: int, limit: float | None) -> Iterator[tuple[int, dict]]:
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    ctx = multiprocessing.get_context("spawn")
    pool = _Pool(jobs, ctx, limit)
    killed: set[int] = set()
    try:
        futures = {pool.submit(fn, i, task): i for i, task in enumerate(tasks)}
        orphans: list[int] = []
        finished: set[int] = set()
        not_done = set(futures)
        while not_done:
            done, not_done = wait(not_done, timeout=None if limit is None else 0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                i = futures[fut]
                finished.add(i)
                try:
                    yield i, fut.result()
                except BrokenProcessPool:
                    orphans.append(i)
                except Exception as err:  # noqa: BLE001 -- the task could not be sent or its result not returned
                    yield i, crashed(tasks[i], err)
            before = set(pool.running)
            if pool.police(finished):
                killed |= before - set(pool.running)
        if orphans:
            # a worker died (e.g. a solver crash) or was killed: rerun each unfinished task alone,
            # so one crasher cannot take the others down with it; a killed one is not rerun
            if set(orphans) - killed:
                log.warning("a worker died; rerunning %d unfinished point(s) one at a time", len(set(orphans) - killed))
            for i in sorted(orphans):
                yield i, _deaf(tasks[i], limit) if i in killed else _isolated(fn, i, tasks[i], ctx, limit)
    finally:
        pool.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _deaf(task: Any, limit: float) -> dict:
    return crashed(task, TimeLimitExceeded(f"the point ran longer than the time limit of {limit:g} s and did not "
                                           "stop when told (its worker was killed)"))


def _isolated(fn, index: int, task, ctx, limit: float | None) -> dict:
    pool = _Pool(1, ctx, limit)
    try:
        fut = pool.submit(fn, index, task)
        while True:
            try:
                return fut.result(timeout=None if limit is None else 0.5)
            except FutureTimeout:
                if pool.police(set()):
                    return _deaf(task, limit)
    except Exception as err:  # noqa: BLE001 -- BrokenProcessPool, or a result that cannot be returned
        return crashed(task, err)
    finally:
        pool.close()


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
