"""Files the harness reads and writes: crash-safe writes and locks, TOML read with errors
that name the file, and values made safe for strict JSON.

Files and folders appear whole or not at all, and per-key locks.

Everything is written under a temporary sibling name (``.<name>.tmp-<pid>-<random>``)
and renamed into place, so a process killed with ``kill -9`` leaves the old state or
the new one, plus at most a temporary that the next writer sweeps away. A folder that
replaces an existing one is swapped by two renames; a crash between them leaves the
old folder as ``.<name>.old-*``, which :func:`atomic_folder` puts back first.

:class:`KeyLock` is an ``O_CREAT | O_EXCL`` lock file holding its owner's host and pid:
two processes that want the same key never both compute it, and a lock whose owner
died (same host, pid gone) or that is older than ``stale_s`` is taken over.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import socket
import tempfile
import time
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import UserError

log = logging.getLogger(__name__)

#: temporaries older than this (s) belong to no live writer
STALE_TMP_S = 3600.0


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def umask() -> int:
    """The process's file-mode creation mask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary sibling, fsync, os.replace. The file gets the
    mode of a plain ``open`` (0666 less the umask), not mkstemp's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.tmp-")
    try:
        os.fchmod(fd, 0o666 & ~umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode())


def sweep_temporaries(folder: Path, name: str, age_s: float = STALE_TMP_S) -> None:
    """Remove ``.<name>.tmp-*`` siblings older than ``age_s`` (left by killed writers), and the
    ``.<name>.old-*`` ones once ``<name>`` itself exists."""
    now = time.time()
    leftovers = list(folder.glob(f".{name}.tmp-*"))
    if (folder / name).exists():
        leftovers += folder.glob(f".{name}.old-*")
    for tmp in leftovers:
        with contextlib.suppress(FileNotFoundError):
            if now - tmp.lstat().st_mtime > age_s:
                shutil.rmtree(tmp) if tmp.is_dir() else tmp.unlink()


def _recover(target: Path) -> None:
    """Put back a folder whose swap was interrupted between its two renames."""
    if target.exists():
        return
    olds = sorted(target.parent.glob(f".{target.name}.old-*"), key=lambda p: p.lstat().st_mtime)
    if olds:
        os.rename(olds[-1], target)
        log.warning("%s: restored the previous version (a replacement was interrupted)", target)


@contextlib.contextmanager
def atomic_folder(target: str | Path) -> Iterator[Path]:
    """Yield an empty temporary sibling folder; on success it replaces ``target`` whole, with
    the mode of a plain ``mkdir`` (0777 less the umask), not mkdtemp's 0700.

    On an exception the temporary is removed and ``target`` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    _recover(target)
    sweep_temporaries(target.parent, target.name)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.tmp-"))
    try:
        tmp.chmod(0o777 & ~umask())
        yield tmp
        for f in tmp.rglob("*"):
            if f.is_file():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_in(tmp: Path, target: Path, tries: int = 20) -> None:
    """Rename ``tmp`` to ``target``, first moving an existing target aside (then removed).

    Another writer may swap the same target at the same time: a rename that loses that
    race is retried, and the last complete folder wins.
    """
    for _ in range(tries):
        old = None
        if target.exists():
            old = target.parent / f".{target.name}.old-{os.getpid()}-{os.urandom(4).hex()}"
            try:
                os.rename(target, old)
            except FileNotFoundError:  # the other writer moved it first
                old = None
        try:
            os.rename(tmp, target)
        except OSError:  # the other writer put its folder there in between: go round again
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            continue
        _fsync_dir(target.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return
    raise OSError(f"{target}: could not replace it (other writers kept replacing it)")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class KeyLock:
    """A non-blocking lock file ``path`` (``O_CREAT | O_EXCL``), taken over when stale."""

    def __init__(self, path: str | Path, stale_s: float = 6 * 3600.0):
        self.path, self.stale_s = Path(path), stale_s
        self.held = False

    def owner(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (FileNotFoundError, ValueError):
            return None

    def _stale(self) -> bool:
        try:
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            return True
        info = self.owner()
        if info is None:  # being written right now, or torn by a kill: trust only its age
            return age > 60.0
        if info.get("host") == socket.gethostname() and not _alive(int(info.get("pid", -1))):
            return True
        return age > self.stale_s

    def free(self) -> bool:
        """No lock file, or a stale one."""
        return not self.path.exists() or self._stale()

    def acquire(self) -> bool:
        """Take the lock if it is free or stale; True when this process holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                if not self._stale():
                    return False
                log.warning("taking over the stale lock %s (owner %s)", self.path, self.owner())
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
                continue
            with os.fdopen(fd, "w") as fh:
                json.dump({"host": socket.gethostname(), "pid": os.getpid(), "since": time.time()}, fh)
            self.held = True
            return True
        return False

    def release(self) -> None:
        if self.held:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            self.held = False

    def __enter__(self) -> "KeyLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def read_toml(path: str | Path, what: str, error: type[UserError] = UserError) -> dict[str, Any]:
    """The parsed file; a missing file or invalid TOML raises ``error`` naming the file."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as err:
        raise error(f"{path}: not valid TOML ({err})") from None


def jsonable(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None and numpy scalars converted,
    recursively through dicts, lists and tuples (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    np = sys.modules.get("numpy")  # not imported: no numpy scalar can exist (the CLI starts without it)
    if np is None:
        return None if isinstance(obj, float) and not math.isfinite(obj) else obj
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def json_default(obj: Any) -> Any:
    """``json.dumps(..., default=json_default)``: numpy scalars as Python numbers, arrays as
    lists (floats keep NaN as the encoder writes it; ``jsonable`` first for strict JSON)."""
    np = sys.modules.get("numpy")
    if np is not None and isinstance(obj, np.generic):
        return obj.item()
    if np is not None and isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")
