"""DEM-coupled ground-truth benchmark harness for granular force inference.

Data flow: config -> deck -> LIGGGHTS -> dumps -> parsers -> Dataset -> perturbations
-> operators -> problem -> solver -> Solution -> metrics -> results.
"""

__version__ = "0.1.0"
