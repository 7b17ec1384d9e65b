"""What every result file carries: versions, git commit, host, time."""

from __future__ import annotations

import datetime
import importlib.metadata
import platform
import subprocess
from functools import lru_cache
from pathlib import Path

from .paths import REPO

PACKAGES = ("numpy", "scipy", "clarabel", "osqp", "pandas", "pyarrow", "matplotlib", "numba", "mkl")


@lru_cache(maxsize=1)
def git_commit() -> str:
    """HEAD commit of the harness checkout, '+dirty' when tracked files other than the
    regenerated results/ have changes (a regeneration rewrites results/ as it goes)."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)results"], cwd=REPO, capture_output=True, text=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


@lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("granular-force-harness", *PACKAGES):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def provenance() -> dict:
    return {
        "git_commit": git_commit(),
        "versions": versions(),
        "machine": {"platform": platform.platform(), "processor": platform.machine(),
                    "cpus": __import__("os").cpu_count()},
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
