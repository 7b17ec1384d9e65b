"""The worker pool under faults: a task that never returns fails by the time limit and the
others go on; a worker that ignores the limit is killed; kill -9 of a run leaves no worker."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from harness.workers import execute

from .test_crash_safety import _run_cmd
from .test_scenarios import basic

REPO = Path(__file__).resolve().parents[1]


def nap(task: tuple[float, bool]) -> dict:
    """Sleep ``task[0]`` s (forever: inf); with ``task[1]``, SIGALRM blocked (a plugin stuck in C)."""
    seconds, deaf = task
    if deaf:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    try:
        time.sleep(1e6 if seconds == float("inf") else seconds)
    except Exception as err:  # noqa: BLE001 -- reported as run_point does
        return {"ok": False, "error": f"{type(err).__name__}: {err}"}
    return {"ok": True, "slept": seconds}


@pytest.mark.parametrize("executor, jobs", [("serial", 1), ("process", 2)])
def test_a_stuck_task_fails_by_the_time_limit_and_the_rest_go_on(executor, jobs):
    tasks = [(0.0, False), (float("inf"), False), (0.1, False)]
    t0 = time.monotonic()
    out = dict(execute(nap, tasks, executor=executor, jobs=jobs, time_limit_s=1.0))
    assert time.monotonic() - t0 < 30
    assert out[0]["ok"] and out[2]["ok"]
    assert not out[1]["ok"] and "TimeLimitExceeded: the point ran longer than the time limit of 1 s" in out[1]["error"]


def test_a_worker_deaf_to_the_alarm_is_killed_and_the_rest_go_on():
    tasks = [(0.0, False), (float("inf"), True), (0.0, False)]
    t0 = time.monotonic()
    out = dict(execute(nap, tasks, executor="process", jobs=2, time_limit_s=1.0))
    assert time.monotonic() - t0 < 60
    assert out[0]["ok"] and out[2]["ok"]
    assert not out[1]["ok"] and "did not stop when told (its worker was killed)" in out[1]["error"]


def _children(pid: int) -> set[int]:
    """Every descendant of ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for c in parents.get(todo.pop(), []):
            found.add(c)
            todo.append(c)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (waiting for its new parent to reap it)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_kill_9_of_a_run_leaves_no_worker(tmp_path, small_dir):  # noqa: F811 -- the fixture
    path = basic(tmp_path, small_dir, replicates=2, xs="[0.5, 1.0]", sleep=60.0)  # 4 points of 60 s
    proc = subprocess.Popen(_run_cmd(path, tmp_path / "cache", tmp_path / "results", jobs=2), cwd=REPO,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while len(list((tmp_path / "cache").rglob("*.lock"))) < 2 and time.time() < deadline:  # both workers busy
            time.sleep(0.05)
        children = _children(proc.pid)
        assert len(children) >= 2, children  # the two workers (and the resource tracker)
        os.kill(proc.pid, signal.SIGKILL)  # the run only: its workers must notice by themselves
        proc.wait()
        time.sleep(5.0)
        assert not [c for c in children if _alive(c)]
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)


def _power(x: int, p: int) -> int:
    if x < 0:
        from harness.errors import UserError
        raise UserError(f"negative {x}")
    time.sleep(0.05 * (3 - x))  # the first tasks finish last
    return x ** p


@pytest.mark.parametrize("jobs", [1, 2])
def test_run_all_keeps_the_task_order_reports_progress_and_raises_a_task_error(jobs):
    from harness.errors import UserError
    from harness.workers import run_all

    seen = []
    assert run_all(_power, [(0, 2), (1, 2), (2, 2), (3, 2)], jobs=jobs,
                   progress=lambda done, total, note: seen.append((done, total, note)), note="sq") == [0, 1, 4, 9]
    assert seen == [(k, 4, "sq") for k in range(1, 5)]
    with pytest.raises(UserError, match=r"_power, task 2 of 2: UserError: negative -1"):
        run_all(_power, [(1, 1), (-1, 1)], jobs=jobs)
