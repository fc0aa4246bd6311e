"""An adaptive design as the protocol resolves it: which procedures (staircases, QUEST,
parsed once from the protocol) adapt which trial parameter of which condition, how they
interleave, and the catch trials between them. Run trial by trial by
:mod:`psychoclick.experiment.adaptive_trials`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # the procedures pull scipy; a protocol without them need not
    from psychoclick.adaptive import Log10Levels, Quest, Staircase


def config_level(config: Mapping[str, Any], value: float) -> float:
    """The level (parameter units) of a procedure setting ``value`` in its intensity units:
    ``10**value`` for ``scale: log10`` (:mod:`psychoclick.adaptive.scaled`), inf
    where that overflows; ``value`` otherwise. For the checks of ``min_value`` and
    ``max_value``, which run before the procedure is parsed (its parser reports a bad scale)."""
    if config.get("scale") != "log10":
        return value
    try:
        return 10.0**value
    except OverflowError:
        return math.inf


@dataclass(frozen=True, kw_only=True)
class AdaptiveDesign:
    """``procedures``: name -> a fresh procedure (immutable; its state is rebuilt from the
    history of answers). ``procedure_conditions``: name -> the condition it adapts (its own
    ``condition`` key in the protocol, else ``condition``). A ``catch_condition`` trial comes
    every ``catch_every`` trials."""

    condition: str
    parameter: str
    procedures: Mapping[str, Staircase | Quest | Log10Levels]
    procedure_conditions: Mapping[str, str]
    interleave: Literal["random", "sequential"] = "random"
    catch_condition: str | None = None
    catch_every: int | None = None
