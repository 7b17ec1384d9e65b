"""The package's layout: stages of the pipeline whose imports run only down, and no circles.

Every import counts, at the top of a file, inside a function or for type hints only: an
import that runs back up is a dependency in the wrong direction whenever it runs."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: the stages from the ground up: a module may import its own stage and the ones below
STAGES = (
    ("foundation", ("harness", "harness.errors", "harness.paths", "harness.files", "harness.provenance",
                    "harness.registry", "harness.workers")),
    ("data", ("harness.data",)),
    ("mechanics", ("harness.mechanics",)),
    ("io", ("harness.io",)),
    ("dem", ("harness.dem",)),
    ("inference", ("harness.inference",)),
    ("analysis", ("harness.analysis",)),
    ("measured", ("harness.measured",)),
    ("sweep", ("harness.sweep",)),
    ("evaluators", ("harness.evaluators",)),
    ("report", ("harness.report",)),
    ("bench", ("harness.bench",)),
    ("cli", ("harness.cli",)),
)
#: at most this many modules beside the stage packages at the top of harness/
TOP_LEVEL_LIMIT = 8


def _stage(module: str) -> int:
    best, level = -1, None
    for i, (_, prefixes) in enumerate(STAGES):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    if level is None:
        raise AssertionError(f"{module} belongs to no stage: add it to STAGES")
    return level


def _imports() -> dict[str, set[str]]:
    """harness module -> the harness modules it imports (anywhere in the file)."""
    graph: dict[str, set[str]] = {}
    for path in (REPO / "harness").rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([mod] if mod else []))
                if mod.startswith("harness"):
                    out.add(mod)
                    out.update(f"{mod}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name.startswith("harness"))
        graph[name] = out
    return {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}


GRAPH = _imports()


def test_every_module_has_a_stage():
    for module in GRAPH:
        _stage(module)


def test_imports_run_only_down_the_stages():
    upward = sorted(f"{m} ({STAGES[_stage(m)][0]}) imports {d} ({STAGES[_stage(d)][0]})"
                    for m, deps in GRAPH.items() for d in deps if _stage(d) > _stage(m))
    assert upward == []


def test_no_import_circles():
    state: dict[str, int] = {}
    circles = []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                circles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [m])
    # a package importing its own submodules (harness.inference -> harness.inference.api) is not a circle
    real = [c for c in circles if not any(b.startswith(a + ".") for a, b in zip(c, c[1:]))]
    assert real == []


def test_the_top_level_holds_the_stages_and_a_few_shared_modules():
    stage_packages = {p.split(".")[1] for _, prefixes in STAGES[1:] for p in prefixes}
    entries = {p.name for p in (REPO / "harness").iterdir() if p.name != "__pycache__"}
    loose = sorted(e for e in entries if e.removesuffix(".py") not in stage_packages and e != "reference")
    assert len(loose) <= TOP_LEVEL_LIMIT, loose


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if _stage(m) < len(STAGES) - 1))
def test_library_modules_do_not_import_the_cli(module):
    assert not any(_stage(d) == len(STAGES) - 1 for d in GRAPH[module])


@pytest.mark.parametrize("old", ["harness.methods", "harness.perturbations", "harness.metrics", "harness.dataset"])
def test_old_module_paths_still_import_with_a_deprecation_warning(old):
    import importlib
    import sys

    import harness

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=harness.MOVED[old]):
        module = importlib.import_module(old)
    assert module is importlib.import_module(harness.MOVED[old])
    assert module.__spec__.name == harness.MOVED[old]


def test_the_sweep_engine_knows_no_evaluator_by_name():
    """The sweep runs any registered evaluator: the default one is named only in harness.registry,
    its settings table and cache-key parts are what it declares (harness/evaluators/inference.py)."""
    named = sorted(p.name for p in (REPO / "harness" / "sweep").glob("*.py") if "inference" in p.read_text().lower())
    assert named == []


def test_the_engine_finds_every_evaluator_in_the_registry():
    from harness.registry import EVALUATORS

    assert {"inference", "paper_readings"} <= set(EVALUATORS.names())
    for entry in EVALUATORS.entries():
        assert isinstance(entry.capabilities["table"], str) and callable(entry.capabilities["code"])


#: functions allowed over MAX_FUNCTION_LINES, each named (none now: keep it empty)
LONG_FUNCTIONS_ALLOWED: set[tuple[str, str]] = set()
MAX_FUNCTION_LINES = 80


def _long_functions() -> set[tuple[str, str]]:
    out = set()
    for path in (REPO / "harness").rglob("*.py"):
        rel = path.relative_to(REPO).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                    out.add((rel, node.name))
    return out


def test_no_function_is_longer_than_80_lines():
    long = _long_functions()
    assert long - LONG_FUNCTIONS_ALLOWED == set(), "split these by concern"
    assert LONG_FUNCTIONS_ALLOWED - long == set(), "now short: take them off the allow-list"
