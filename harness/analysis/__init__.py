"""Analyses of datasets that need no inference (DEM statistics of Table IV, Figs. 3-4)."""
