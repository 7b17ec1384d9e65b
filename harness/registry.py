"""One registration mechanism for everything a user adds: methods, solvers, perturbations,
metrics, dataset readers and scenario evaluators.

Each kind has a ``Registry`` with a declared contract (a signature check run when a piece
registers, not when a point runs). Built-ins and outside code register the same way:

    from harness.registry import PERTURBATIONS

    @PERTURBATIONS.register("wall_bias", draws=False)
    def wall_bias(ds, *, rng, factor):           # (ds, *, rng, **params) -> Dataset
        ...

Outside packages declare entry points in their own ``pyproject.toml`` (groups
``harness.methods``, ``harness.solvers``, ``harness.perturbations``, ``harness.metrics``,
``harness.readers``, ``harness.evaluators``); each entry point names a module (importing it registers what it
decorates) or a callable (registered under the entry point's name). A quick experiment
names ``"path/to/file.py:function"`` or ``"module:function"`` wherever a name is asked for.
A plugin that fails to import is listed with its error and refused, by name, when used.
"""

from __future__ import annotations

import dis
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import logging
import sys
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from .errors import UserError

log = logging.getLogger(__name__)


class RegistrationError(UserError, TypeError):
    """A plugin does not meet its kind's contract, or cannot be imported (names the plugin)."""


class NotRegistered(UserError, KeyError):
    """No piece of this kind is registered under the name asked for."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


@dataclass(frozen=True)
class Entry:
    """One registered piece. ``origin``: "built-in", "entry point <dist>", "module <m>" or
    "file <path>"; ``capabilities``: what its kind declares (e.g. ``draws`` for a
    perturbation, ``unit`` for a metric)."""

    kind: str
    name: str
    obj: Any
    origin: str
    version: str
    description: str = ""
    capabilities: dict[str, Any] = field(default_factory=dict)

    @property
    def code_hash(self) -> str:
        """Hash of the code this piece runs (its source and the functions it calls, see
        ``code_hash``) and its version: what a cached result of it depends on."""
        return code_hash(self.obj, self.version)

    def describe(self) -> dict[str, Any]:
        """JSON-able summary for ``harness methods --json``."""
        caps = {k: v for k, v in self.capabilities.items() if _jsonable(v)}
        return {"kind": self.kind, "name": self.name, "origin": self.origin, "version": self.version,
                "description": self.description, "imports": True, **caps}


@dataclass(frozen=True)
class Broken:
    """A plugin that was declared (entry point) but could not be imported."""

    kind: str
    name: str
    origin: str
    error: str

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "name": self.name, "origin": self.origin, "version": "",
                "description": "", "imports": False, "error": self.error}


Contract = Callable[[str, Any, dict[str, Any]], dict[str, Any]]


class Registry:
    """Named pieces of one kind. ``contract(name, obj, capabilities)`` checks a piece when it
    registers and returns its capabilities completed (e.g. parameter names read from the
    signature); it raises RegistrationError on a mismatch."""

    def __init__(self, kind: str, group: str, contract: Contract, builtins: tuple[str, ...] = ()):
        self.kind, self.group, self.contract = kind, group, contract
        self._builtins = builtins  # modules whose import registers the built-ins
        self._entries: dict[str, Entry] = {}
        self._broken: dict[str, Broken] = {}
        self._loaded = False
        self._loading_origin: str | None = None  # set while an entry point's module imports

    # -- registering -------------------------------------------------------------------
    def register(self, name: str, obj: Any = None, *, description: str = "", version: str | None = None,
                 origin: str | None = None, replace: bool = False, **capabilities: Any):
        """Register ``obj`` under ``name`` (or decorate: ``@REG.register(name, ...)``)."""
        if obj is None:
            def decorator(fn):
                self.register(name, fn, description=description, version=version, origin=origin,
                              replace=replace, **capabilities)
                return fn
            return decorator
        if not isinstance(name, str) or not name:
            raise RegistrationError(f"{self.kind} plugin {obj!r}: the name must be a non-empty string")
        where = origin or self._loading_origin or _origin_of(obj)
        try:
            caps = self.contract(name, obj, dict(capabilities))
        except RegistrationError as err:
            raise RegistrationError(f"{self.kind} {name!r} ({where}): {err}") from None
        old = self._entries.get(name)
        if old is not None and not replace and old.obj is not obj:
            raise RegistrationError(f"{self.kind} {name!r} ({where}) is already registered by {old.origin}; "
                                    "pick another name or pass replace=True")
        doc = description or (inspect.getdoc(obj) or "").split("\n")[0]
        self._entries[name] = Entry(self.kind, name, obj, where, version or _version_of(obj), doc, caps)
        self._broken.pop(name, None)
        return obj

    def mark_broken(self, name: str, origin: str, error: str) -> None:
        """Record a piece that cannot be used (e.g. its package is missing): listed, refused by name."""
        if name not in self._entries:
            self._broken[name] = Broken(self.kind, name, origin, error)

    # -- looking up --------------------------------------------------------------------
    def get(self, name: str) -> Entry:
        """The entry for ``name``: a registered name, or "file.py:function" / "module:function"."""
        self._load()
        if name in self._entries:
            return self._entries[name]
        if name in self._broken:
            b = self._broken[name]
            raise RegistrationError(f"{self.kind} {name!r} ({b.origin}) failed to import: {b.error}")
        if ":" in name:
            return self._load_spec(name)
        raise NotRegistered(f"unknown {self.kind} {name!r}; registered: {', '.join(self.names()) or 'none'}"
                            f" (or give 'path/to/file.py:function' or 'module:function')")

    def __contains__(self, name: str) -> bool:
        self._load()
        return name in self._entries

    def names(self) -> list[str]:
        self._load()
        return sorted(self._entries)

    def entries(self) -> list[Entry]:
        self._load()
        return [self._entries[n] for n in sorted(self._entries)]

    def broken(self) -> list[Broken]:
        self._load()
        return list(self._broken.values())

    def __iter__(self) -> Iterator[Entry]:
        return iter(self.entries())

    # -- loading -----------------------------------------------------------------------
    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True
        for module in self._builtins:
            importlib.import_module(module)
        for ep in _entry_points(self.group):
            dist = getattr(ep.dist, "name", None) or ep.module
            origin = f"entry point {dist}"
            try:
                self._loading_origin = origin
                obj = ep.load()
            except Exception as err:  # noqa: BLE001 -- any import failure is the plugin's
                self._broken[ep.name] = Broken(self.kind, ep.name, origin, f"{type(err).__name__}: {err}")
                log.warning("%s plugin %r (%s) failed to import: %s", self.kind, ep.name, origin, err)
                continue
            finally:
                self._loading_origin = None
            if isinstance(obj, types.ModuleType) or (ep.name in self._entries and self._entries[ep.name].obj is obj):
                continue  # importing the module registered its pieces
            version = getattr(ep.dist, "version", None)
            try:
                self.register(ep.name, obj, origin=origin, version=version)
            except RegistrationError as err:
                self._broken[ep.name] = Broken(self.kind, ep.name, origin, str(err))

    def _load_spec(self, spec: str) -> Entry:
        """Register and return the callable named "path/to/file.py:function" or "module:function"."""
        target, _, attr = spec.rpartition(":")
        if not target or not attr:
            raise NotRegistered(f"{self.kind} {spec!r}: give 'path/to/file.py:function' or 'module:function'")
        if target.endswith(".py"):
            path = Path(target).expanduser().resolve()
            if not path.is_file():
                raise RegistrationError(f"{self.kind} {spec!r}: no file {path}")
            module = import_file(path)
            origin = f"file {path}"
        else:
            try:
                module = importlib.import_module(target)
            except Exception as err:  # noqa: BLE001
                raise RegistrationError(f"{self.kind} {spec!r}: cannot import module {target!r} "
                                        f"({type(err).__name__}: {err})") from None
            origin = f"module {target}"
        obj = getattr(module, attr, None)
        if obj is None:
            raise RegistrationError(f"{self.kind} {spec!r}: {origin} has no attribute {attr!r}")
        if spec in self._entries:
            return self._entries[spec]
        for e in list(self._entries.values()):  # the file registered it itself (decorator)
            if e.obj is obj:
                return e
        self.register(spec, obj, origin=origin)
        return self._entries[spec]


def _entry_points(group: str) -> list[importlib.metadata.EntryPoint]:
    try:
        return list(importlib.metadata.entry_points(group=group))
    except Exception as err:  # noqa: BLE001 -- a broken distribution must not stop the harness
        log.warning("cannot list entry points of %s: %s", group, err)
        return []


def import_file(path: Path) -> types.ModuleType:
    """Import a plugin's ``.py`` file once per process (under a name derived from its path)."""
    name = "harness_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as err:  # noqa: BLE001
        del sys.modules[name]
        raise RegistrationError(f"cannot import {path} ({type(err).__name__}: {err})") from None
    return module


def _origin_of(obj: Any) -> str:
    module = getattr(obj, "__module__", "") or ""
    if module == "harness" or module.startswith("harness."):
        return "built-in"
    if module.startswith("harness_plugin_"):
        return f"file {getattr(sys.modules.get(module), '__file__', '?')}"
    return f"module {module}"


def _version_of(obj: Any) -> str:
    module = (getattr(obj, "__module__", "") or "").split(".")[0]
    if module == "harness":
        return _dist_version("granular-force-harness")
    for dist in importlib.metadata.packages_distributions().get(module, []):
        return _dist_version(dist)
    return "unversioned"


@lru_cache(maxsize=None)
def _dist_version(dist: str) -> str:
    """The installed version of distribution ``dist``, read once per process (every
    registration asks: 48 reads of the METADATA file took ~0.1 s of a cold harness infer)."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "unversioned"


def _jsonable(v: Any) -> bool:
    return isinstance(v, (str, int, float, bool, type(None))) or (
        isinstance(v, (list, tuple)) and all(_jsonable(x) for x in v)) or (
        isinstance(v, dict) and all(isinstance(k, str) and _jsonable(x) for k, x in v.items()))


# -- code hashes ---------------------------------------------------------------------------

@lru_cache(maxsize=1024)
def code_hash(obj: Any, version: str = "") -> str:
    """sha256 of the source of ``obj`` and of every function or class it refers to by a
    global name that is defined in the same top-level package (followed recursively), plus
    ``version``: a change to the code a piece runs changes its hash; a new function
    elsewhere in the same file does not."""
    h = hashlib.sha256(version.encode())
    for text in _closure_sources(obj):
        h.update(text.encode())
    return h.hexdigest()


def _closure_sources(obj: Any) -> list[str]:
    if hasattr(obj, "load_target"):  # a lazily imported callable: hash what it runs
        obj = obj.load_target()
    root = (getattr(obj, "__module__", "") or "").split(".")[0]
    seen: dict[int, str] = {}
    stack = [obj]
    while stack:
        o = stack.pop()
        o = inspect.unwrap(o) if callable(o) else o
        if id(o) in seen:
            continue
        seen[id(o)] = _source(o)
        for ref in _references(o):
            mod = (getattr(ref, "__module__", "") or "").split(".")[0]
            if mod == root and id(ref) not in seen:
                stack.append(ref)
    return sorted(seen.values())


@lru_cache(maxsize=4096)
def _source_of(qualname: str, module: str, fallback: str) -> str:
    obj = sys.modules.get(module)
    for part in qualname.split("."):
        obj = getattr(obj, part, None)
    try:
        return f"{module}.{qualname}\n" + inspect.getsource(obj)
    except (OSError, TypeError):
        return fallback


def _source(o: Any) -> str:
    module, qual = getattr(o, "__module__", "") or "", getattr(o, "__qualname__", "") or ""
    if "<" in qual or not module:  # lambdas, local functions: read them directly
        try:
            return inspect.getsource(o)
        except (OSError, TypeError):
            return repr(o)
    return _source_of(qual, module, repr(o))


def _references(o: Any) -> list[Any]:
    """Globals a function (or each method of a class) names, and the functools.partial target."""
    codes, glob = [], {}
    if inspect.isclass(o):
        for v in vars(o).values():
            f = getattr(v, "__func__", v)
            if inspect.isfunction(f):
                codes.append(f.__code__)
                glob = f.__globals__
        glob = glob or vars(sys.modules.get(o.__module__, types.ModuleType("x")))
    elif inspect.isfunction(o):
        codes, glob = [o.__code__], o.__globals__
    elif hasattr(o, "func"):  # functools.partial
        return [o.func]
    else:
        return []
    names: set[str] = set()
    root = str(glob.get("__name__", "")).split(".")[0]
    # (module of the same package, the names taken from it): `from .x import f` inside a
    # function, and module.function through a module global
    modules: list[tuple[types.ModuleType, set[str]]] = []
    while codes:
        c = codes.pop()
        names.update(c.co_names)
        modules += _local_imports(c, str(glob.get("__package__") or ""), root)
        codes.extend(k for k in c.co_consts if isinstance(k, types.CodeType))
    refs = []
    for n in sorted(names):
        ref = glob.get(n)
        if isinstance(ref, types.ModuleType):
            if ref.__name__.split(".")[0] == root:
                modules.append((ref, names))
        elif _is_code(ref):
            refs.append(ref)
    for module, attrs in modules:
        refs += [getattr(module, a) for a in sorted(attrs) if _is_code(getattr(module, a, None))]
    return refs


def _local_imports(code: types.CodeType, package: str, root: str) -> list[tuple[types.ModuleType, set[str]]]:
    """(module, names taken from it) of each ``from M import a, b`` in this code object
    whose M is in the package ``root`` (imports inside a function, often there to break an
    import cycle; others are not imported here); ``import M`` takes every name the code
    uses of M, as a module global does."""
    out, instructions = [], list(dis.get_instructions(code))
    for k, ins in enumerate(instructions):
        if ins.opname != "IMPORT_NAME":
            continue
        level = instructions[k - 2].argval if k >= 2 and instructions[k - 2].opname == "LOAD_CONST" else 0
        try:
            name = importlib.util.resolve_name("." * int(level or 0) + ins.argval, package) if level else ins.argval
            if name.split(".")[0] != root:
                continue
            module = sys.modules.get(name) or importlib.import_module(name)
        except (ImportError, ValueError, TypeError):
            continue
        taken = set()  # the IMPORT_FROMs (each followed by its STORE) right after it
        for i in instructions[k + 1:]:
            if i.opname == "IMPORT_FROM":
                taken.add(i.argval)
            elif not i.opname.startswith("STORE_"):
                break
        out.append((module, taken or set(code.co_names)))
    return out


def _is_code(o: Any) -> bool:
    """A function or class, or a wrapper of a function (a numba dispatcher's __wrapped__)."""
    return inspect.isclass(o) or (callable(o) and inspect.isfunction(inspect.unwrap(o)))


# -- the kinds -----------------------------------------------------------------------------

def _params(obj: Any, name: str) -> inspect.Signature:
    if not callable(obj):
        raise RegistrationError(f"{obj!r} is not callable")
    try:
        return inspect.signature(obj)
    except (TypeError, ValueError) as err:
        raise RegistrationError(f"cannot read the signature of {obj!r} ({err})") from None


def _perturbation_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """(ds, *, rng, **params) -> Dataset; ``draws`` (bool) says whether it uses rng;
    ``bounds`` maps a parameter to (low, high) checked before any point runs."""
    sig = _params(obj, name)
    ps = list(sig.parameters.values())
    if not ps or ps[0].kind not in (ps[0].POSITIONAL_ONLY, ps[0].POSITIONAL_OR_KEYWORD):
        raise RegistrationError("the first parameter must be the Dataset, positional: (ds, *, rng, **params)")
    if "rng" not in sig.parameters:
        raise RegistrationError("it must take a keyword argument 'rng' (a numpy Generator): (ds, *, rng, **params)")
    caps.setdefault("draws", True)  # undeclared: assume it draws, so the seed enters the cache key
    if not isinstance(caps["draws"], bool):
        raise RegistrationError("draws= must be True or False (whether it uses rng)")
    params = [p for p in ps[1:] if p.name != "rng" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    caps["params"] = [p.name for p in params]
    caps["required"] = [p.name for p in params if p.default is p.empty]
    caps["accepts_any"] = any(p.kind == p.VAR_KEYWORD for p in ps)
    bounds = caps.setdefault("bounds", {})
    unknown = set(bounds) - set(caps["params"])
    if unknown:
        raise RegistrationError(f"bounds for unknown parameter(s) {sorted(unknown)}; parameters: {caps['params']}")
    return caps


METRIC_FIELDS = ("unit", "label")
#: what "better" means for a metric: lower, higher, closer to zero (a signed error), or
#: nothing (the metric describes the input, e.g. a count of contacts)
DIRECTIONS = ("lower", "higher", "zero", "none")
#: default absolute floor of a move, per unit: the solver-invariance tolerances (a solver or
#: formulation change alone moves a metric by less; shared/spec/benchmarks.md)
DEFAULT_FLOORS = {"1": 1e-4, "deg": 0.05, "count": 0.5}


def _metric_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """fn(evaluation) -> float, with ``unit`` and ``label`` (plot label); ``by_class``
    (optional) a name template with "{cls}" for the strength-class variants, e.g.
    "theta_e{cls}_deg" -> theta_e_deg, theta_e_strong_deg, theta_e_strong2_deg. The facts
    every report and regression check reads: ``direction`` (one of DIRECTIONS, default
    "lower"), ``percent`` (shown in percent in the paper-style tables, default False),
    ``floor`` (the smallest change, in the metric's unit, that counts as a move; default by
    unit, DEFAULT_FLOORS, else 0) and ``exact`` (the level below which |value| is an exact
    answer, e.g. 1e-8 for f_e; default None: no such level)."""
    sig = _params(obj, name)
    required = [p for p in sig.parameters.values() if p.default is p.empty
                and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(required) != 1:
        raise RegistrationError("a metric takes one positional argument, the Evaluation: fn(ev) -> float")
    for k in METRIC_FIELDS:
        if not isinstance(caps.get(k), str):
            raise RegistrationError(f"declare {k}= (a string)")
    tmpl = caps.get("by_class")
    if tmpl is not None:
        if "{cls}" not in tmpl or tmpl.format(cls="") != name:
            raise RegistrationError(f"by_class={tmpl!r} must contain '{{cls}}' and give {name!r} for cls=''")
        if "select" not in sig.parameters:
            raise RegistrationError("a metric with by_class takes a keyword 'select' (the class's contact mask)")
    if "lower_is_better" in caps:
        raise RegistrationError("lower_is_better= is replaced by direction= (one of " + ", ".join(DIRECTIONS) + ")")
    if caps.setdefault("direction", "lower") not in DIRECTIONS:
        raise RegistrationError(f"direction={caps['direction']!r}; choose from {', '.join(DIRECTIONS)}")
    if not isinstance(caps.setdefault("percent", False), bool):
        raise RegistrationError(f"percent={caps['percent']!r} must be True or False")
    floor = caps.setdefault("floor", DEFAULT_FLOORS.get(caps["unit"], 0.0))
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not floor >= 0:
        raise RegistrationError(f"floor={floor!r} must be a number >= 0 (in the metric's unit)")
    exact = caps.setdefault("exact", None)
    if exact is not None and (isinstance(exact, bool) or not isinstance(exact, (int, float)) or not exact > 0):
        raise RegistrationError(f"exact={exact!r} must be None or a number > 0 (in the metric's unit)")
    return caps


def _method_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """method(measured: Dataset, settings: dict) -> MethodResult (see harness.inference.methods)."""
    sig = _params(obj, name)
    positional = [p for p in sig.parameters.values() if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(positional) < 2 and not any(p.kind == p.VAR_POSITIONAL for p in sig.parameters.values()):
        raise RegistrationError("a method takes (measured: Dataset, settings: dict) and returns a MethodResult")
    return caps


def _solver_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """solve(problem: Problem, **options) -> Solution; ``package`` names what to install."""
    sig = _params(obj.__call__ if hasattr(obj, "load_target") else obj, name)
    if not sig.parameters:
        raise RegistrationError("a solver takes (problem: Problem, **options) and returns a Solution")
    return caps


def _reader_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """read(path) -> Dataset; optional ``detect(path) -> bool`` to recognise its folders/files."""
    sig = _params(obj, name)
    if not sig.parameters:
        raise RegistrationError("a reader takes (path) and returns a Dataset")
    if "detect" in caps and not callable(caps["detect"]):
        raise RegistrationError("detect= must be a callable (path) -> bool")
    return caps


#: the evaluator of a scenario that names none
DEFAULT_EVALUATOR = "inference"
#: the scenario table whose keys are a point's settings, for an evaluator that declares no other
DEFAULT_SETTINGS_TABLE = "inference"
_EVALUATOR_HOOKS = ("settings", "key", "measure_code", "remeasure", "metrics")


def _evaluator_contract(name: str, obj: Any, caps: dict[str, Any]) -> dict[str, Any]:
    """evaluate(point) -> PointResult (harness.sweep), declaring what the sweep engine asks of it:

    - ``table``: the scenario table whose keys are the point's settings (default "inference");
    - ``settings(raw) -> dict``: the settings in canonical form, defaults filled in (the
      cache key's), raising UserError on a bad one (run on every point before any runs;
      default: the keys as given, sorted);
    - ``key(point, canonical) -> dict``: cache-key parts beyond the evaluator's own code
      (e.g. versions), with under ``"code"`` the hashes of code it picks by name at run time;
    - ``code``: the function whose code closure is the evaluator's (default: ``obj``);
    - ``measure_code() -> str`` and ``remeasure(point, forces_n, stored) -> (metrics,
      arrays)``: a cached point measured with other metric code is re-measured from its
      stored forces (``stored``: the cached entry, its "metrics" and "info");
    - ``fields``: {setting: default} a ``--set`` may name (default: the scenario's own keys);
    - ``metrics() -> names``: the metrics it reports, checked against the outputs (default:
      any name)."""
    sig = _params(obj, name)
    if not sig.parameters:
        raise RegistrationError("an evaluator takes (point: Point) and returns a PointResult")
    caps.setdefault("table", DEFAULT_SETTINGS_TABLE)
    if not isinstance(caps["table"], str) or not caps["table"]:
        raise RegistrationError("table= must name the scenario table of its settings")
    caps.setdefault("code", obj)
    for hook in _EVALUATOR_HOOKS:
        caps.setdefault(hook, None)
        if caps[hook] is not None and not callable(caps[hook]):
            raise RegistrationError(f"{hook}= must be a callable")
    if (caps["measure_code"] is None) != (caps["remeasure"] is None):
        raise RegistrationError("declare both measure_code= and remeasure=, or neither")
    if caps.setdefault("fields", None) is not None and not isinstance(caps["fields"], dict):
        raise RegistrationError("fields= must map each setting to its default")
    return caps


METHODS = Registry("method", "harness.methods", _method_contract, builtins=("harness.inference.methods",))
SOLVERS = Registry("solver", "harness.solvers", _solver_contract, builtins=("harness.inference.solvers",))
PERTURBATIONS = Registry("perturbation", "harness.perturbations", _perturbation_contract,
                         builtins=("harness.data.perturbations",))
METRICS = Registry("metric", "harness.metrics", _metric_contract, builtins=("harness.inference.metrics",))
READERS = Registry("reader", "harness.readers", _reader_contract,
                   builtins=("harness.io.readers", "harness.dem.stage_reader", "harness.measured.reader"))
EVALUATORS = Registry("evaluator", "harness.evaluators", _evaluator_contract,
                      builtins=("harness.evaluators.inference", "harness.evaluators.paper_readings"))

ALL = {"method": METHODS, "solver": SOLVERS, "perturbation": PERTURBATIONS, "metric": METRICS, "reader": READERS,
       "evaluator": EVALUATORS}
