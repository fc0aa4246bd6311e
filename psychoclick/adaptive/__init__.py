"""Adaptive threshold procedures: up/down staircases, QUEST and their interleaving.

These are psychoclick's equivalents of PsychoPy's ``StairHandler``, ``QuestHandler`` and
``MultiStairHandler`` (``psychopy/data/staircase.py``), rewritten as pure state machines:

* every procedure is an immutable object whose state is a function of
  ``(settings, history)`` only; ``update(level, response)`` returns a *new* object and never
  mutates the old one, so a session can keep every intermediate state, and
  ``from_history(settings, trials)`` rebuilds exactly the same state after a crash (from
  ``trials.csv``);
* nothing reads a clock or a global random state; :class:`Interleaved` draws its random
  pass orders from a copy of the ``numpy.random.Generator`` it is given.

``response=True`` means "yes, I felt a click". Staircase levels are in whatever unit the
caller chooses; QUEST's Weibull takes levels in log10 units (see :mod:`.staircase` and
:mod:`.quest`); :class:`Log10Levels` (a protocol's ``scale: log10``) runs a procedure on log10
of the level it presents.

Modules: :mod:`.procedure` (the protocol, :class:`Estimate`, :class:`ProcedureFinishedError`),
:mod:`.checks` (argument checks), :mod:`.staircase`, :mod:`.quest`, :mod:`.scaled`,
:mod:`.interleave`, :mod:`.config` (:func:`procedure_from_config`) and :mod:`.design` (an
adaptive design: which procedures adapt which parameter of which condition).

The base layer: nothing here imports the rest of psychoclick but its errors, so the session
runner (:mod:`psychoclick.experiment`) and the report (``analysis/adaptive.py``, which
replays a session's trials through these classes) share one implementation. The names below
load on first use: :mod:`.design` is imported by every protocol, and the procedures pull
scipy, which a protocol without them need not.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from psychoclick.adaptive.config import procedure_from_config
    from psychoclick.adaptive.interleave import Interleaved
    from psychoclick.adaptive.procedure import Estimate, Procedure, ProcedureFinishedError
    from psychoclick.adaptive.quest import Quest, QuestSettings, p_yes
    from psychoclick.adaptive.scaled import Log10Levels
    from psychoclick.adaptive.staircase import Staircase, StaircaseSettings

#: each public name and the module that defines it
_WHERE = {
    "Estimate": "procedure",
    "Interleaved": "interleave",
    "Log10Levels": "scaled",
    "Procedure": "procedure",
    "ProcedureFinishedError": "procedure",
    "Quest": "quest",
    "QuestSettings": "quest",
    "Staircase": "staircase",
    "StaircaseSettings": "staircase",
    "p_yes": "quest",
    "procedure_from_config": "config",
}
__all__ = [
    "Estimate",
    "Interleaved",
    "Log10Levels",
    "Procedure",
    "ProcedureFinishedError",
    "Quest",
    "QuestSettings",
    "Staircase",
    "StaircaseSettings",
    "p_yes",
    "procedure_from_config",
]


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f"psychoclick.adaptive.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'psychoclick.adaptive' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_WHERE])
