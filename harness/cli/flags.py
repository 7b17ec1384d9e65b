"""Argument types of the command line: numbers checked for finiteness and range as argparse
parses them, so ``--tol -1``, ``--stress-noise nan`` or ``--seed -1`` end in one usage line
(exit code 2) before anything is read or solved; and output folders checked writable before
anything is computed."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from ..errors import UserError


def real(lo: float | None = None, *, above: float | None = None, hi: float | None = None) -> Callable[[str], float]:
    """A finite float with ``lo <= x`` (or ``above < x``) and ``x <= hi``, each when given."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"{text!r}: a finite number is needed")
        if lo is not None and x < lo:
            raise argparse.ArgumentTypeError(f"{text}: must be >= {lo:g}")
        if above is not None and x <= above:
            raise argparse.ArgumentTypeError(f"{text}: must be > {above:g}")
        if hi is not None and x > hi:
            raise argparse.ArgumentTypeError(f"{text}: must be <= {hi:g}")
        return x
    parse.__name__ = "number"  # argparse names the type in "invalid number value"
    return parse


def whole(lo: int | None = 0) -> Callable[[str], int]:
    """An integer ``>= lo`` (no bound when ``lo`` is None)."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if lo is not None and n < lo:
            raise argparse.ArgumentTypeError(f"{n}: must be >= {lo}")
        return n
    parse.__name__ = "integer"
    return parse


def writable_folder(folder: Path, what: str) -> None:
    """Make ``folder`` (checked before anything is computed); a UserError naming it and the flag
    ``what`` when it cannot be made or written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"{what} {folder}: cannot be made ({err.strerror or err})") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{what} {folder}: not writable")
