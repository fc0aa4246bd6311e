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
:mod:`.checks` (argument checks), :mod:`.staircase`, :mod:`.quest`, :mod:`.scaled`, :mod:`.interleave` and
:mod:`.config` (:func:`procedure_from_config`).
"""

from psychoclick.experiment.adaptive.config import procedure_from_config
from psychoclick.experiment.adaptive.interleave import Interleaved
from psychoclick.experiment.adaptive.procedure import Estimate, Procedure, ProcedureFinishedError
from psychoclick.experiment.adaptive.quest import Quest, QuestSettings, p_yes
from psychoclick.experiment.adaptive.scaled import Log10Levels
from psychoclick.experiment.adaptive.staircase import Staircase, StaircaseSettings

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
