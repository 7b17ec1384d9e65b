"""Force-inference engine: problem assembly, solver back-ends, high-level ``infer``.

    Dataset -> build_problem -> Problem -> solvers.solve -> Solution -> metrics
"""

from .api import InferenceResult, InferenceSettings, infer
from .problem import Problem, build_problem
from .solution import STATUSES, InferenceError, Solution
from .solvers import available_solvers, get_solver, solve

__all__ = ["InferenceResult", "InferenceSettings", "infer", "Problem", "build_problem",
           "STATUSES", "InferenceError", "Solution", "available_solvers", "get_solver", "solve"]
