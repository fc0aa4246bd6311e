"""A procedure from a YAML-style mapping (a protocol file's ``design.adaptive.procedures``)."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, fields
from typing import Any

from psychoclick.adaptive.quest import Quest, QuestSettings
from psychoclick.adaptive.scaled import SCALES, Log10Levels
from psychoclick.adaptive.staircase import Staircase, StaircaseSettings
from psychoclick.errors import ParameterError

_METHODS = ("staircase", "quest")


def _field_names(cls: type) -> tuple[list[str], list[str]]:
    all_names = [f.name for f in fields(cls)]
    required = [
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
    ]
    return all_names, required


def _did_you_mean(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if close:
        return f"did you mean {close[0]!r}?"
    return "allowed: " + ", ".join(repr(c) for c in sorted(choices))


def procedure_from_config(config: Mapping[str, Any]) -> Staircase | Quest | Log10Levels:
    """Build a fresh procedure from a YAML-style mapping.

    ``{method: staircase, <StaircaseSettings fields>}`` or
    ``{method: quest, <QuestSettings fields>}``, where QUEST's own ``method`` (trial
    placement) is spelt ``quest_method``. ``scale: log10`` (default ``linear``) runs the
    procedure on log10 of the level (:class:`~.scaled.Log10Levels`: PsychoPy's convention
    for QUEST), its settings then in log10 units. Unknown keys are rejected with a did-you-mean;
    every error is a :class:`ParameterError` (a ValueError) naming the field, the rule and
    the value.
    """
    if not isinstance(config, Mapping):
        raise ParameterError(
            f"a procedure config must be a mapping (got {type(config).__name__}: {config!r})"
        )
    if "method" not in config:
        raise ParameterError("missing required key 'method' (must be one of 'staircase', 'quest')")
    method = config["method"]
    if not isinstance(method, str) or method not in _METHODS:
        hint = _did_you_mean(method, _METHODS) if isinstance(method, str) else ""
        if isinstance(method, str) and method in ("quantile", "mean", "mode"):
            hint = "QUEST's trial placement is the key 'quest_method'"
        raise ParameterError(
            f"'method' must be one of 'staircase', 'quest' (got method={method!r})"
            + (f"; {hint}" if hint else "")
        )
    cls: type = StaircaseSettings if method == "staircase" else QuestSettings
    names, required = _field_names(cls)
    names = names + ["scale"]
    scale = config.get("scale", "linear")
    if not isinstance(scale, str) or scale not in SCALES:
        raise ParameterError(
            f"'scale' must be one of {', '.join(repr(s) for s in SCALES)} (got scale={scale!r})"
        )
    kwargs = {k: v for k, v in config.items() if k not in ("method", "scale")}
    if method == "quest":
        names = [n for n in names if n != "method"] + ["quest_method"]
        if "quest_method" in kwargs:
            kwargs["method"] = kwargs.pop("quest_method")
    unknown = [k for k in config if k != "method" and k not in names]
    if unknown:
        issues = []
        for key in unknown:
            shown = key if isinstance(key, str) else repr(key)
            hint = _did_you_mean(key, names) if isinstance(key, str) else ""
            issues.append(f"unknown key {shown!r} for method {method!r} ({hint})")
        raise ParameterError("; ".join(issues))
    missing = [n for n in required if n not in kwargs]
    if missing:
        raise ParameterError(
            f"missing required key(s) {', '.join(repr(m) for m in missing)} for method {method!r}"
        )
    settings = cls(**kwargs)
    procedure = Staircase(settings=settings) if method == "staircase" else Quest(settings=settings)
    return Log10Levels(procedure=procedure) if scale == "log10" else procedure
