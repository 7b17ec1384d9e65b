"""Check a whole scenario before any point runs: every step against its registered
signature and bounds, the settings against the evaluator, the outputs against the
plot kinds and the metrics the evaluator reports. One message per problem, each naming the file, the
key and the allowed values."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..errors import UserError
from ..data.perturbations import check_step
from ..registry import EVALUATORS, PERTURBATIONS
from .model import DATASET_COLUMNS

if TYPE_CHECKING:
    from .model import Point, Scenario


class ScenarioError(UserError):
    """A scenario file is malformed: the message names the file and the key."""

PLOT_KINDS = ("curve", "binned", "pdf", "regression")
#: per-contact arrays a binned or pdf plot may show (the metrics' Evaluation.contact_arrays)
CONTACT_ARRAYS = ("f_gt_norm", "f_se_norm", "fn_se_norm", "f_e_norm", "theta_deg")
OUTPUT_KEYS = ("plot", "x", "y", "hue", "metrics", "table", "contact_arrays", "bins", "gaussian", "gaussian_of",
               "logx", "logy", "n_bins", "ranges", "ncols", "x_label", "x_scale", "published", "fits")
TRENDS = ("increasing", "decreasing", "flat", "below", "above")


def validate_scenario(scenario: Scenario, points: list[Point], resolve=None) -> None:
    """Raise ScenarioError listing every problem of ``scenario`` and its expanded ``points``
    (nothing is run). ``resolve(name)`` finds a dataset (raising UserError when it cannot):
    a scenario none of whose datasets exists is an error (some missing cells of a grid are
    left out and reported at run time instead)."""
    where = str(scenario.path)
    problems: list[str] = []
    if scenario.kind != "sweep":
        return
    if not points:
        problems.append("the sweep expands to zero points (an empty sweep or case axis?)")
    elif resolve is not None:
        missing = {}
        for name in dict.fromkeys(p.dataset for p in points):
            try:
                resolve(name)
            except UserError as err:
                missing[name] = str(err)
        if len(missing) == len({p.dataset for p in points}):
            problems += [f"dataset: {msg}" for msg in missing.values()]
    problems += _chain_problems(points)
    problems += _settings_problems(scenario, points)
    problems += _output_problems(scenario)
    if problems:
        raise ScenarioError(f"{where}: {len(problems)} problem(s):\n  - " + "\n  - ".join(dict.fromkeys(problems)))


def _chain_problems(points: list[Point]) -> list[str]:
    out, seen = [], set()
    for p in points:
        for k, (name, params) in enumerate(p.chain):
            key = (name, repr(sorted(params.items())))
            if key in seen:
                continue
            seen.add(key)
            try:
                PERTURBATIONS.get(name)
                check_step(name, params)
            except UserError as err:
                out.append(f"chain step {k + 1}: {err}")
    return out


def _settings_problems(scenario: Scenario, points: list[Point]) -> list[str]:
    canonical = EVALUATORS.get(scenario.evaluator).capabilities["settings"]
    if canonical is None:
        return []
    out, seen = [], set()
    for p in points:
        key = repr(sorted(p.settings.items(), key=str))
        if key in seen:
            continue
        seen.add(key)
        try:
            canonical(p.settings)
        except UserError as err:
            out.append(f"{scenario.table}: {err}")
    return out


def _output_problems(s: Scenario) -> list[str]:
    o, out = s.outputs, []
    reported = EVALUATORS.get(s.evaluator).capabilities["metrics"]
    custom = reported is None
    metrics = set() if custom else set(reported())
    columns = set(s.axes) | set(DATASET_COLUMNS)
    for key in o:
        if key not in OUTPUT_KEYS:
            out.append(f"outputs.{key}: unknown key; known: {', '.join(OUTPUT_KEYS)}")
    kind = o.get("plot")
    if kind is not None and kind not in PLOT_KINDS:
        out.append(f"outputs.plot = {kind!r}: unknown plot; choose from {', '.join(PLOT_KINDS)}")
    if kind in ("binned", "pdf"):
        allowed = CONTACT_ARRAYS
        if kind == "pdf" and "y" not in o:
            out.append("outputs.y: a pdf plot needs the per-contact arrays to show, e.g. y = [\"f_se_norm\"]")
    else:
        allowed = None if custom else sorted(metrics)
    for y in _list(o.get("y", [])):
        if allowed is not None and y not in allowed:
            out.append(f"outputs.y: {y!r} is not {'a per-contact array' if kind in ('binned', 'pdf') else 'a metric'}; "
                       f"choose from {', '.join(_near(y, allowed))}")
    if not custom:
        for m in _list(o.get("metrics", [])) + _list(o.get("table", {}).get("metrics", [])):
            if m not in metrics:
                out.append(f"outputs.metrics: unknown metric {m!r}; choose from {', '.join(_near(m, metrics))}")
        for k, exp in enumerate(s.expect):
            if exp.get("metric") not in metrics:
                out.append(f"expect entry {k + 1}: unknown metric {exp.get('metric')!r}; "
                           f"choose from {', '.join(_near(str(exp.get('metric')), metrics))}")
    for k, exp in enumerate(s.expect):
        if exp.get("trend") not in TRENDS:
            out.append(f"expect entry {k + 1}: trend {exp.get('trend')!r}; choose from {', '.join(TRENDS)}")
    for key in ("x",):
        if key in o and kind in ("curve",) and o[key] not in columns:
            out.append(f"outputs.{key} = {o[key]!r}: not an axis or dataset column; choose from {', '.join(sorted(columns))}")
    for h in _list(o.get("hue", [])):
        if h not in columns:
            out.append(f"outputs.hue: {h!r} is not an axis or dataset column; choose from {', '.join(sorted(columns))}")
    for part in ("rows", "columns"):
        for c in _list(o.get("table", {}).get(part, [])):
            if c not in columns:
                out.append(f"outputs.table.{part}: {c!r} is not an axis; choose from {', '.join(sorted(columns))}")
    return out


def _list(v: Any) -> list[Any]:
    return [v] if isinstance(v, str) else list(v or [])


def _near(name: str, allowed) -> list[str]:
    """The allowed values, closest matches to ``name`` first (at most 12 shown)."""
    import difflib

    allowed = sorted(allowed)
    close = difflib.get_close_matches(name, allowed, n=5, cutoff=0.5)
    rest = [a for a in allowed if a not in close]
    shown = close + rest
    return shown[:12] + (["..."] if len(shown) > 12 else [])
