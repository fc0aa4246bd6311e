"""JSON-safe conversion of the report's numbers: NaN and infinities become null."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


def to_jsonable(value: Any) -> Any:
    """Plain JSON types for ``value``: numpy scalars unwrapped, NaN/inf to None, frames to records.

    JSON has no NaN; writing one (as Python's json does by default) makes a file that strict
    parsers (JavaScript, jq, R's jsonlite in strict mode) reject.
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, pd.DataFrame):
        return [to_jsonable(row) for row in value.to_dict(orient="records")]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_jsonable(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset | np.ndarray | pd.Series):
        return [
            to_jsonable(v) for v in (sorted(value) if isinstance(value, set | frozenset) else value)
        ]
    if value is pd.NA or value is pd.NaT:
        return None
    raise TypeError(f"cannot convert {type(value).__name__} to JSON: {value!r}")


def dumps(value: Any) -> str:
    """Indented JSON text; ``allow_nan=False`` guarantees the conversion missed nothing."""
    return json.dumps(to_jsonable(value), indent=2, allow_nan=False, ensure_ascii=False) + "\n"
