"""What every result file carries: versions, git commit, host, time; and the code hash of each
result folder made outside `harness regenerate` (RESULT_FOLDERS), by which it is fresh or stale."""

from __future__ import annotations

import ast
import datetime
import hashlib
import importlib.metadata
import io
import json
import platform
import subprocess
import tokenize
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .files import atomic_write_text
from .paths import REPO

PACKAGES = ("numpy", "scipy", "clarabel", "osqp", "pandas", "pyarrow", "matplotlib", "numba", "mkl")


@lru_cache(maxsize=1)
def git_commit() -> str:
    """HEAD commit of the harness checkout, '+dirty' when tracked files other than those the
    harness writes itself have changes (a regeneration rewrites results/ as it goes, and
    `harness measured-validate` the generated part of docs/measured_data.md)."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)results", ":(exclude)docs/measured_data.md"],
                               cwd=REPO, capture_output=True, text=True).stdout.strip()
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


# ---- code hashes of the result folders made outside `harness regenerate` ------------------


@dataclass(frozen=True)
class Record:
    """One record of a result folder: the JSON file (in the folder) that a making command
    writes, the key of its entry under ``"outputs"`` (None: the file's top level is the
    entry), and the command that writes it. An entry holds ``code_hash`` and ``seconds``."""

    file: str
    output: str | None
    command: str


@dataclass(frozen=True)
class ResultFolder:
    """A folder of results/ that `harness regenerate` does not make. Its code hash covers the
    files the numbers depend on: every repository module the ``modules`` import (statically,
    anywhere in a file, transitively; harness/provenance.py, which only records, excepted)
    and the files matching ``extra`` (globs from the repository: code imported by name, such
    as the solver back-ends, and the input data). ``minutes``: how long the folder takes to
    remake on this 2-core machine, for when no record says it."""

    name: str
    records: tuple[Record, ...]
    modules: tuple[str, ...]
    extra: tuple[str, ...]
    minutes: float


RESULT_FOLDERS = (
    ResultFolder(
        "measured_validation",
        (Record("validation_provenance.json", None, "harness measured-validate"),
         Record("sweep_small80_provenance.json", None, "harness measured-validate --sweep small80 --replicates 10"),
         Record("sweep_uniaxial_E1GPa_P0.1MPa_provenance.json", None,
                "harness measured-validate --sweep uniaxial_E1GPa_P0.1MPa --replicates 6")),
        ("harness.measured.validation",),
        ("harness/inference/solvers/*.py", "datasets/*axial_E*GPa_P*MPa/*", "tests/data/small_uniaxial/**/*",
         "results/fig17/provenance.json#extras.regression"),
        # at 0fa744c: the grid 167 s on 2 workers, the two sweeps 33 s and 39 s (2026-12-18)
        minutes=4),
    ResultFolder(
        "dem_protocols",
        (Record("provenance.json", None, "harness dem protocols --seeds 1 2 (LIGGGHTS; --cached-only reports "
                                         "the runs of its cache, --cache DIR)"),),
        ("harness.analysis.dem_protocols",),
        ("harness/inference/solvers/*.py", "liggghts_inputs/**/*", "harness/reference/published_values.toml",
         "datasets/*axial_E1GPa_P0.1MPa/*", "datasets/*axial_E1GPa_P0.5MPa/*", "datasets/*axial_E1GPa_P1MPa/*"),
        # the 26 LIGGGHTS runs of --seeds 1 2: 23,185 s of run wall summed (results/dem_protocols/
        # provenance.json, liggghts_seconds; sessions 9-10, some of it paused), about 3.2 h on 2
        # jobs; from a cache that keeps the runs, measured again in about 15 s
        minutes=195),
    ResultFolder(
        "inference_scaling",
        (Record("provenance.json", "scaling.csv",
                "python -m tests.benchmarks.scaling --sizes 600 2500 10000 20000 --configs ipm; then --configs "
                "faer1 --sizes 600 2500 10000 --append; then --configs ipm --sizes 100000 --append --time-limit 1800"),
         Record("provenance.json", "bench591.csv", "python -m tests.benchmarks.compare --rounds 3"),
         Record("provenance.json", "sweep_reuse.csv", "python -m tests.benchmarks.sweep_reuse --draws 8 --rounds 3")),
        ("tests.benchmarks.scaling", "tests.benchmarks.compare", "tests.benchmarks.sweep_reuse"),
        ("harness/inference/solvers/*.py", "datasets/uniaxial_E1GPa_P0.1MPa/*"),
        # results/inference_scaling/README.md: the 100,000-sphere row 13 min, Clarabel's rows 3 min,
        # the ipm's 1 min, compare and sweep_reuse 1-2 min
        minutes=20),
)


def result_folder(name: str) -> ResultFolder:
    """The RESULT_FOLDERS entry called ``name`` (KeyError naming the known ones)."""
    for f in RESULT_FOLDERS:
        if f.name == name:
            return f
    raise KeyError(f"{name!r} is not a result folder of RESULT_FOLDERS ({', '.join(f.name for f in RESULT_FOLDERS)})")


def _module_file(module: str, root: Path) -> Path | None:
    """The file of a dotted module name under ``root`` (a module or a package), or None."""
    base = root.joinpath(*module.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imported(path: Path, root: Path) -> set[str]:
    """Dotted names a file imports (absolute and relative; each ``from X import a`` also as X.a)."""
    parts = path.relative_to(root).with_suffix("").parts
    package = list(parts[:-1])
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                mod = ".".join(package[: len(package) - node.level + 1] + ([mod] if mod else []))
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def module_closure(modules: tuple[str, ...], root: Path = REPO) -> set[Path]:
    """The files of ``modules``, of every repository module they import, transitively, and of
    the packages (``__init__.py``) above each: what Python runs when they are imported."""
    seen: set[Path] = set()
    todo = [m for m in modules]
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for k in range(1, len(parts) + 1):  # the packages above run first
            path = _module_file(".".join(parts[:k]), root)
            if path is not None and path not in seen:
                seen.add(path)
                todo.extend(_imported(path, root))
    return seen


#: significant digits of the numbers of a JSON part that a hash covers, so that a fit the same
#: code makes again leaves what depends on it fresh: its inputs differ in their last bits (a
#: worker's cone kernels, NumPy or numba, add the large cones' sums in different orders), which
#: the nonlinear fits' optimizer carries to the 1e-8 level (two regenerates of one commit:
#: Fig. 17's linear fits moved by up to 4e-14, the floor-power and saturating ones by up to
#: 5.4e-8). Five digits is well above that and well below the fits' standard errors (1e-3 to
#: 1e-1 of the values); a value that happens to lie on a rounding boundary still turns the
#: folder stale (about 1 regenerate in 200, from those moves), which a remake answers
JSON_DIGITS = 5


def _rounded(value):
    """``value`` with every float rounded to JSON_DIGITS significant digits (lists and dicts through)."""
    if isinstance(value, float):
        return float(f"{value:.{JSON_DIGITS}g}")
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _content(path: Path, key: str | None) -> bytes:
    """A file's bytes with line ends normalised to \\n (text files), or the canonical JSON of the
    value at dotted ``key`` of a JSON file, its floats rounded (JSON_DIGITS; null when absent)."""
    if key is not None:
        value = json.loads(path.read_text()) if path.is_file() else None
        for k in key.split("."):
            value = value.get(k) if isinstance(value, dict) else None
        return json.dumps(_rounded(value), sort_keys=True).encode()
    data = path.read_bytes()
    if path.suffix == ".py":
        return _code_text(data)
    return data if b"\0" in data else data.replace(b"\r\n", b"\n")


def _code_text(data: bytes) -> bytes:
    """Python source without its comments, docstrings, blank lines and trailing spaces (an edit
    of those leaves a folder fresh); the bytes as they are when the file does not parse."""
    try:
        text = data.decode("utf-8")
        tree = ast.parse(data)
        comments = {t.start[0]: t.start[1] for t in tokenize.generate_tokens(io.StringIO(text).readline)
                    if t.type == tokenize.COMMENT}
    except (SyntaxError, UnicodeDecodeError, tokenize.TokenError):
        return data
    docstrings: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        first = body[0] if isinstance(body, list) and body else None
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) \
                and isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                and isinstance(first.value.value, str) and first.lineno > getattr(node, "lineno", 0):
            docstrings.update(range(first.lineno, first.end_lineno + 1))
    kept = (line[:comments.get(k, len(line))].rstrip() for k, line in enumerate(text.splitlines(), 1)
            if k not in docstrings)
    return "\n".join(line for line in kept if line).encode()


def _ignored(path: Path) -> bool:
    """Files a checkout makes by itself (byte code, numba caches, editor back-ups)."""
    return "__pycache__" in path.parts or path.suffix in (".pyc", ".pyo") or path.name.endswith("~") \
        or any(p.startswith(".") for p in path.parts)


def folder_files(folder: ResultFolder, root: Path = REPO) -> dict[str, tuple[Path, str | None]]:
    """Relative path (with ``#key`` for a JSON part) -> (file, key): what ``folder``'s hash covers."""
    files = {p for p in module_closure(folder.modules, root) if p != root / "harness" / "provenance.py"}
    out = {p.relative_to(root).as_posix(): (p, None) for p in files}
    for pattern in folder.extra:
        glob, _, key = pattern.partition("#")
        if key:
            out[pattern] = (root / glob, key)
            continue
        for p in root.glob(glob):
            rel = p.relative_to(root)
            if p.is_file() and not _ignored(rel):
                out[rel.as_posix()] = (p, None)
    return out


def code_hash(folder: ResultFolder | str, root: Path = REPO) -> str:
    """sha256 (16 hex digits) of the paths and contents of what ``folder``'s numbers depend on
    (folder_files; Python files without comments and docstrings): the same on any clean
    checkout of the same sources, whatever the mtimes."""
    folder = result_folder(folder) if isinstance(folder, str) else folder
    h = hashlib.sha256()
    for rel, (path, key) in sorted(folder_files(folder, root).items()):
        h.update(rel.encode() + b"\0" + _content(path, key) + b"\0")
    return h.hexdigest()[:16]


@dataclass(frozen=True)
class RecordState:
    """A record as found: its hash and seconds (None when not recorded), the current hash."""

    folder: str
    record: Record
    recorded: str | None
    current: str
    seconds: float | None

    @property
    def fresh(self) -> bool:
        return self.recorded == self.current

    @property
    def what(self) -> str:
        """results/<folder>/<file>[ outputs.<key>]."""
        return f"results/{self.folder}/{self.record.file}" + (f" (outputs.{self.record.output})"
                                                               if self.record.output else "")


def record_entry(path: Path, output: str | None) -> dict:
    """The entry of a record file (its top level, or ``outputs[output]``); {} when absent."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if output is not None:
        data = data.get("outputs", {}).get(output, {}) if isinstance(data, dict) else {}
    return data if isinstance(data, dict) else {}


def folder_state(folder: ResultFolder | str, results: Path | None = None, root: Path = REPO) -> list[RecordState]:
    """Each record of ``folder`` under ``results`` (default <root>/results) against the current hash."""
    folder = result_folder(folder) if isinstance(folder, str) else folder
    current = code_hash(folder, root)
    base = (results or root / "results") / folder.name
    out = []
    for rec in folder.records:
        entry = record_entry(base / rec.file, rec.output)
        seconds = entry.get("seconds")
        out.append(RecordState(folder.name, rec, entry.get("code_hash"), current,
                               float(seconds) if isinstance(seconds, (int, float)) else None))
    return out


def write_record(path: Path, entry: dict, output: str | None = None) -> None:
    """Write ``entry`` as the record file ``path`` (output None) or as its ``outputs[output]``,
    keeping the file's other entries."""
    if output is None:
        data = entry
    else:
        data = json.loads(path.read_text()) if path.is_file() else {}
        data.setdefault("outputs", {})[output] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2, default=str) + "\n")
