"""Errors raised on a malformed measured-data folder (shown to the user without a traceback)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

from ..errors import UserError


class MeasuredDataError(UserError, ValueError):
    """A measured-data folder is missing, malformed or inconsistent; the message names
    the file, the row (CSV line) and the id."""


class MeasuredConfigError(MeasuredDataError):
    """The TOML file of constants and units is malformed."""


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """' (did you mean 'x'?)' when a close candidate exists, else ''."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
