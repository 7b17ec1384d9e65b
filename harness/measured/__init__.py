"""Force inference on measured (user-supplied) data, with error estimates made without ground truth.

Read a measured-data folder (particles, contacts, optional walls tables and a TOML file of
constants and units; docs/measured_data.md), validate it, infer the forces, and estimate
their errors by the regression on A and by Monte-Carlo synthetic noise (spec section 9).
"""

from .config import MeasuredConfig
from .errors import MeasuredDataError
from .export import export_measured
from .reader import MeasuredData, read_measured

__all__ = ["MeasuredConfig", "MeasuredData", "MeasuredDataError", "export_measured", "read_measured"]
