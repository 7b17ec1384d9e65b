"""Nothing half-written: atomic folders and files, per-key locks, two runs on one cache, kill -9.

The kill tests really kill a child process (its whole process group, with its workers
and LIGGGHTS) and check that what is on disk is the old state or the new one, and that
the next run resumes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from harness.files import KeyLock, atomic_folder, atomic_write_text
from harness.data.dataset import Dataset, DatasetError

from .test_scenarios import basic

REPO = Path(__file__).resolve().parents[1]


# ---- the building blocks -------------------------------------------------------------------

def test_a_failed_folder_write_leaves_the_old_folder(tmp_path):
    target = tmp_path / "out"
    with atomic_folder(target) as tmp:
        (tmp / "a.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_folder(target) as tmp:
            (tmp / "a.txt").write_text("new, half")
            raise RuntimeError("killed")
    assert (target / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary left behind
    with atomic_folder(target) as tmp:
        (tmp / "b.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["b.txt"]  # replaced whole


def test_an_interrupted_swap_is_undone(tmp_path):
    target = tmp_path / "out"
    old = tmp_path / ".out.old-123-abcd"  # a writer died between its two renames
    old.mkdir()
    (old / "a.txt").write_text("old")
    with atomic_folder(target) as tmp:
        assert (target / "a.txt").read_text() == "old"  # put back before anything else
        (tmp / "a.txt").write_text("new")
    assert (target / "a.txt").read_text() == "new"


def test_atomic_text_and_refused_foreign_folder(tmp_path, small_dir):
    path = atomic_write_text(tmp_path / "x" / "f.json", "{}")
    assert path.read_text() == "{}" and [p.name for p in path.parent.iterdir()] == ["f.json"]
    ds = Dataset.load(small_dir / "small")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(DatasetError, match="holds more than a dataset"):
        ds.save(tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_key_lock_is_exclusive_and_stale_locks_are_taken_over(tmp_path):
    lock = tmp_path / "k.lock"
    first, second = KeyLock(lock), KeyLock(lock)
    assert first.acquire() and not second.acquire()
    first.release()
    assert second.acquire()
    second.release()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    import socket
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": int(dead.stdout), "since": time.time()}))
    assert KeyLock(lock).acquire()  # its owner is gone
    lock.write_text(json.dumps({"host": "elsewhere", "pid": 1, "since": time.time()}))
    assert not KeyLock(lock).acquire()  # another host's live lock is respected
    assert KeyLock(lock, stale_s=0.0).acquire()  # until it is too old


# ---- harness run ---------------------------------------------------------------------------

def _run_cmd(path: Path, cache: Path, results: Path, jobs: int = 1) -> list[str]:
    return [sys.executable, "-m", "harness.cli.main", "run", str(path), "--cache-dir", str(cache), "--results-dir",
            str(results), "--jobs", str(jobs), "--no-progress"]


def _assert_cache_whole(cache: Path) -> set[str]:
    entries = list(cache.rglob("*.json"))
    for p in entries:
        assert json.loads(p.read_text())["ok"], p
    assert all(time.time() - p.stat().st_mtime < 3600 for p in cache.rglob(".*.tmp-*"))
    return {p.stem for p in entries}


def test_two_runs_on_one_cache_compute_each_point_once(tmp_path, small_dir):
    path = basic(tmp_path, small_dir, replicates=3, xs="[0.5, 1.0, 2.0]", sleep=0.4)  # 9 points
    cache, log = tmp_path / "cache", tmp_path / "calls.log"
    env = {**os.environ, "HARNESS_TEST_LOG": str(log)}
    procs = [subprocess.Popen(_run_cmd(path, cache, tmp_path / "results"), cwd=REPO, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    calls = log.read_text().splitlines()
    assert len(calls) == 9 == len(set(calls)), calls  # every point computed exactly once
    assert len(_assert_cache_whole(cache)) == 9 and not list(cache.rglob("*.lock"))
    assert len(pd.read_csv(tmp_path / "results" / "basic" / "tidy.csv")) == 9
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["basic"]


def test_a_killed_run_leaves_old_or_new_results_and_resumes(tmp_path, small_dir):
    path = basic(tmp_path, small_dir, replicates=2, xs="[0.5, 1.0, 2.0]", sleep=0.3)  # 6 points
    cache, results = tmp_path / "cache", tmp_path / "results"
    env = {**os.environ, "HARNESS_TEST_LOG": str(tmp_path / "first.log")}
    proc = subprocess.Popen(_run_cmd(path, cache, results), cwd=REPO, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not list(cache.rglob("*.lock")) and time.time() < deadline:  # a worker is inside a point
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = _assert_cache_whole(cache)
    assert len(done) < 6 and not (results / "basic").exists()
    assert list(cache.rglob("*.lock"))  # the dead owner's lock is left ...
    env["HARNESS_TEST_LOG"] = str(tmp_path / "second.log")
    out = subprocess.run(_run_cmd(path, cache, results), cwd=REPO, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr  # ... and taken over: the run resumes
    assert len((tmp_path / "second.log").read_text().splitlines()) == 6 - len(done)
    first = (results / "basic" / "tidy.csv").read_text()
    # killed while rewriting the results: the folder is the old one or the new one, never a mix
    for delay in (0.0,):
        proc = subprocess.Popen(_run_cmd(path, cache, results), cwd=REPO, env=env, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 120
        while not list(results.glob(".basic.tmp-*")) and time.time() < deadline:  # writing the results
            time.sleep(0.01)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        names = sorted(p.name for p in (results / "basic").iterdir())
        assert {"tidy.csv", "aggregate.csv", "checks.json", "provenance.json"} <= set(names), names
        assert (results / "basic" / "tidy.csv").read_text() == first
        assert json.loads((results / "basic" / "provenance.json").read_text())["n_points"] == 6


# ---- harness dataset build -----------------------------------------------------------------

@pytest.mark.liggghts
def test_a_killed_dataset_build_leaves_nothing_half_written_and_resumes(tmp_path):
    spec = tmp_path / "datasets.toml"
    spec.write_text(textwrap.dedent("""
        [[run]]
        geometry = "uniaxial"
        n_particles = 80
        box_edge_m = 0.006
        pressures_pa = [1e5]
    """))
    out, runs = tmp_path / "datasets", tmp_path / "runs"
    code = (f"from pathlib import Path; from harness.dem.batch import build_datasets; "
            f"build_datasets(Path({str(out)!r}), spec=Path({str(spec)!r}), cache_dir=Path({str(runs)!r}), "
            f"jobs=1)")
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not any(p.stat().st_size > 2000 for p in runs.rglob("screen.log")):
        time.sleep(0.1)  # LIGGGHTS is running
    os.killpg(proc.pid, signal.SIGKILL)  # the build, its worker and LIGGGHTS
    proc.wait()
    assert not [p for p in out.glob("uniaxial*")] and not list(runs.rglob("result.json"))
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    ds = Dataset.load(out / "uniaxial_E1GPa_P0.1MPa")  # whole and valid
    assert ds.n_particles == 80 and ds.meta["name"] == "uniaxial_E1GPa_P0.1MPa"
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporaries left


def test_the_point_cache_sweeps_old_temporaries_and_keeps_fresh_ones(tmp_path):
    from harness.sweep.cache import PointCache

    cache = PointCache(tmp_path)
    cache.put("ab12", {"ok": True})
    assert json.loads(cache.path("ab12").read_text())["ok"]
    old, fresh = tmp_path / "ab" / ".ab34.json.tmp-dead", tmp_path / "ab" / ".ab56.json.tmp-live"
    old.write_text("{")
    fresh.write_text("{")
    os.utime(old, (time.time() - 7200, time.time() - 7200))
    PointCache(tmp_path)
    assert not old.exists() and fresh.exists()
    assert not list(tmp_path.rglob(".ab12*"))  # put left no temporary of its own


def test_files_and_folders_get_the_users_umask(tmp_path):
    """mkstemp and mkdtemp make 0600 and 0700; the atomic writers give what open and mkdir would."""
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        with atomic_folder(tmp_path / "folder") as tmp:
            (tmp / "b.txt").write_text("y")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "folder").stat().st_mode & 0o777 == 0o750
