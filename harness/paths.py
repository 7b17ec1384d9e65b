"""Where the harness finds its own files: the repository and the default folders in it."""

from __future__ import annotations

from pathlib import Path

#: the repository (the checkout this package is installed from)
REPO = Path(__file__).resolve().parents[1]
#: the shipped ground-truth datasets
SHIPPED = REPO / "datasets"
#: the scenario files, one per table or figure
DEFAULT_SCENARIOS = REPO / "scenarios"
#: the regenerated tables, figures and report
DEFAULT_RESULTS = REPO / "results"
#: the point cache of the scenario runner
DEFAULT_POINT_CACHE = REPO / ".cache" / "points"
#: the LIGGGHTS deck templates and the list of shipped runs
TEMPLATE_DIR = REPO / "liggghts_inputs"
#: values and readings taken from the paper (packaged with harness)
REFERENCE_DIR = Path(__file__).resolve().parent / "reference"
