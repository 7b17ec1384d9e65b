"""Reading the TOML files users write (DEM configs, scenarios, dataset lists, measured.toml)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .errors import UserError


def read_toml(path: str | Path, what: str, error: type[UserError] = UserError) -> dict[str, Any]:
    """The parsed file; a missing file or invalid TOML raises ``error`` naming the file."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as err:
        raise error(f"{path}: not valid TOML ({err})") from None
