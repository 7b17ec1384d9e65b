"""DEM-coupled ground-truth benchmark harness for granular force inference.

Data flow, one stage package each: data (the Dataset) -> mechanics (K_eq, K_st, b) ->
io (readers) -> dem (LIGGGHTS runs) -> inference (problem, solvers, methods, metrics) ->
sweep (scenarios expanded into cached points) -> evaluators -> report (tables, figures,
the published comparison) -> cli. Imports run only down that list.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__version__ = "0.1.0"

#: module paths of earlier releases that plugins may import, and where they live now
MOVED = {
    "harness.dataset": "harness.data.dataset",
    "harness.perturbations": "harness.data.perturbations",
    "harness.conventions": "harness.data.conventions",
    "harness.operators": "harness.mechanics.operators",
    "harness.equilibrium": "harness.mechanics.equilibrium",
    "harness.readers": "harness.io.readers",
    "harness.methods": "harness.inference.methods",
    "harness.metrics": "harness.inference.metrics",
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Import an old module path as its new module, with a DeprecationWarning."""

    def find_spec(self, name, path=None, target=None):
        if name in MOVED:
            return importlib.util.spec_from_loader(name, self)
        return None

    def create_module(self, spec):
        warnings.warn(f"{spec.name} is deprecated; import {MOVED[spec.name]}", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(MOVED[spec.name])
        self._own_spec = module.__spec__
        return module

    def exec_module(self, module):
        module.__spec__ = self._own_spec  # the import system set it to the old name's


sys.meta_path.append(_MovedModules())
