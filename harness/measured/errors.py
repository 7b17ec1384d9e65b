"""Errors raised on a malformed measured-data folder (shown to the user without a traceback)."""

from __future__ import annotations

from ..errors import UserError
from ..data.table_checks import did_you_mean

__all__ = ["MeasuredConfigError", "MeasuredDataError", "did_you_mean"]


class MeasuredDataError(UserError, ValueError):
    """A measured-data folder is missing, malformed or inconsistent; the message names
    the file, the row (CSV line) and the id."""


class MeasuredConfigError(MeasuredDataError):
    """The TOML file of constants and units is malformed."""
