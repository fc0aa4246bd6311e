"""The grid of a power analysis: protocol fields and their values (``stimulus.f2_n=0.5,0.7``),
their cartesian product, and each point's protocol, resolved and checked like a ``--set``."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from psychoclick.errors import ParameterError, ProtocolError, require
from psychoclick.experiment.study import Study

#: at most this many grid points (each is a study simulated R times)
MAX_GRID_POINTS = 100


@dataclass(frozen=True, kw_only=True)
class GridAxis:
    """One ``--grid FIELD=V1,V2,...``: a protocol field and the values it takes."""

    field: str
    values: tuple[object, ...]

    def __post_init__(self) -> None:
        require(bool(self.field), "'field' must be a protocol field path (got field='')")
        require(len(self.values) >= 1, f"'values' of {self.field} must not be empty")
        require(len(set(map(repr, self.values))) == len(self.values),
                f"'values' of {self.field} must differ (got {list(self.values)})")


def parse_grid(items: Sequence[str]) -> tuple[GridAxis, ...]:
    """``["stimulus.f2_n=0.5,0.7,1.0", ...]`` -> axes (each value parsed as YAML, as
    ``--set`` does); ProtocolError, naming the item, for anything else."""
    import yaml

    axes, seen = [], set()
    for item in items:
        field, sep, values = item.partition("=")
        field = field.strip()
        if not sep or not field or not values.strip():
            raise ProtocolError(f"--grid {item!r}: expected FIELD.PATH=V1,V2,..., e.g. "
                                f"stimulus.f2_n=0.5,0.7,1.0")
        if field in seen:
            raise ProtocolError(f"--grid {item!r}: {field} is already a grid axis")
        seen.add(field)
        parsed = []
        for text in values.split(","):
            try:
                parsed.append(yaml.safe_load(text))
            except yaml.YAMLError as exc:
                raise ProtocolError(f"--grid {item!r}: {text.strip()!r} is not a YAML "
                                    f"value") from exc
        try:
            axes.append(GridAxis(field=field, values=tuple(parsed)))
        except ParameterError as exc:
            raise ProtocolError(f"--grid {item!r}: {exc}") from exc
    return tuple(axes)


def grid_points(axes: Sequence[GridAxis]) -> list[dict[str, object]]:
    """Every combination of the axes' values, the first axis slowest (``[{}]``: no grid)."""
    return [dict(zip((a.field for a in axes), combo, strict=True))
            for combo in itertools.product(*(a.values for a in axes))]


def grid_label(point: Mapping[str, object]) -> str:
    """``stimulus.f2_n=0.5 design.repetitions=5``, or ``protocol`` for no override."""
    return " ".join(f"{k}={v}" for k, v in point.items()) or "protocol"


def load_grid(protocol: str | Path, axes: Sequence[GridAxis], *, seed: int | None = None
              ) -> list[tuple[dict[str, object], Study]]:
    """(overrides, study) of every grid point, each resolved and checked before anything
    is simulated; a protocol error names the grid point, on one line."""
    from psychoclick.experiment.protocol import load_study

    points = grid_points(axes)
    require(len(points) <= MAX_GRID_POINTS, f"the grid must have at most {MAX_GRID_POINTS} "
                                            f"points (got {len(points)})")
    out = []
    for point in points:
        try:
            study, _ = load_study(protocol, seed=seed, overrides=point)
        except ProtocolError as exc:
            where = "" if not point else f" at grid point {grid_label(point)}"
            raise ProtocolError(f"{protocol}{where}: " + "; ".join(str(exc).splitlines()),
                                exc.issues) from exc
        out.append((point, study))
    if len({s.adaptive is not None for _, s in out}) > 1:
        raise ProtocolError(f"--grid: every grid point must be adaptive or none "
                            f"({protocol})")
    return out


