"""Readers of DEM output files (LIGGGHTS and LAMMPS dumps, the LIGGGHTS log), one module per format."""
