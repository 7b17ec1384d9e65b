"""Readers of LIGGGHTS output files (one module per format)."""
