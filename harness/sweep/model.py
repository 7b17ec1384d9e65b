"""The sweep's model: a scenario as parsed from its file, and the points it expands into."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..registry import DEFAULT_EVALUATOR, DEFAULT_SETTINGS_TABLE

#: columns of the tidy table taken from each point's dataset (an axis may be named after one)
DATASET_COLUMNS = ("dataset", "geometry", "pressure_pa", "youngs_modulus_pa", "n_particles", "size_ratio")
#: columns of the tidy table that an axis may not be named after (an axis named like a
#: dataset column, e.g. ``geometry``, must carry the same values)
RESERVED = {"replicate", "chain", "seed", "ok", "status", "failure", "cached", "elapsed_s", "n_replicates"}


@dataclass(frozen=True)
class Point:
    """One evaluation: a fully resolved configuration plus the labels that place it in the sweep.
    ``settings``: the keys of the evaluator's table (the scenario's, with the case's merged in)."""

    scenario: str
    labels: dict[str, Any]
    dataset: str
    chain: tuple[tuple[str, dict[str, Any]], ...]
    settings: dict[str, Any]
    seed: int
    replicate: int
    evaluator: str = DEFAULT_EVALUATOR
    contact_arrays: bool = False
    #: modules or "file.py" paths imported before the point runs (they register plugins)
    plugins: tuple[str, ...] = ()

    def describe(self) -> str:
        """A one-line description (for failure reports)."""
        labels = ", ".join(f"{k}={v}" for k, v in self.labels.items())
        chain = " -> ".join(f"{n}({', '.join(f'{k}={v}' for k, v in p.items())})" for n, p in self.chain) or "exact"
        return f"{self.scenario}[{labels}; replicate {self.replicate}] dataset={Path(self.dataset).name} chain={chain}"


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file; ``raw`` keeps the file's full content for provenance.
    ``settings``: the keys of the table ``table`` that the evaluator reads (its settings);
    ``kind``: "sweep" (points run by an evaluator) or "dem" (a DEM protocol, no points)."""

    name: str
    path: Path
    kind: str
    title: str
    paper_ref: str
    order: float
    description: str
    seed: int
    replicates: int
    dataset: str
    settings: dict[str, Any]
    chain: list[dict[str, Any]]
    sweep: dict[str, list[Any]]
    cases: dict[str, list[dict[str, Any]]]
    evaluator: str
    outputs: dict[str, Any]
    expect: list[dict[str, Any]]
    raw: dict[str, Any] = field(repr=False)
    plugins: tuple[str, ...] = ()
    table: str = DEFAULT_SETTINGS_TABLE

    @property
    def axes(self) -> list[str]:
        """Names of the sweep and case axes, in declaration order (the tidy table's label columns)."""
        return [*self.sweep, *self.cases]

    @property
    def contact_arrays(self) -> bool:
        return bool(self.outputs.get("contact_arrays", False))
