"""Several named procedures run in interleaved passes (PsychoPy's ``MultiStairHandler``).

Nothing here reads a global random state: :class:`Interleaved` draws its random pass orders
from a copy of the ``numpy.random.Generator`` it is given.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Literal

import numpy as np

from psychoclick.adaptive.checks import as_choice
from psychoclick.adaptive.procedure import Estimate, Procedure, ProcedureFinishedError
from psychoclick.errors import ParameterError

InterleavedTrial = tuple[str, float, bool]
"""One trial of an interleaved run: (procedure name, level, response)."""


def _same_state(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return a == b


class Interleaved:
    """Several named procedures run in interleaved passes (PsychoPy ``MultiStairHandler``).

    Each pass presents every unfinished procedure once: in the order given
    (``order='sequential'``) or in an order drawn from ``rng`` (``order='random'``, a
    permutation per pass). ``rng`` is copied, never advanced: give a Generator dedicated to
    the interleaving (one child of the session's SeedSequence) and the same seed rebuilds
    the same schedule. Immutable: :meth:`update` returns a new object. Finished when every
    procedure is.
    """

    __slots__ = ("_procedures", "_order", "_rng", "_pass", "_history")

    _procedures: dict[str, Procedure]
    _order: Literal["sequential", "random"]
    _rng: np.random.Generator | None
    _pass: tuple[str, ...]
    _history: tuple[InterleavedTrial, ...]

    def __init__(
        self,
        procedures: Mapping[str, Procedure],
        *,
        order: Literal["sequential", "random"] = "random",
        rng: np.random.Generator | None = None,
    ) -> None:
        if not isinstance(procedures, Mapping) or not procedures:
            raise ParameterError(
                f"'procedures' must be a non-empty mapping of name -> procedure "
                f"(got procedures={procedures!r})"
            )
        for name, proc in procedures.items():
            if not isinstance(name, str) or not name:
                raise ParameterError(f"procedure names must be non-empty strings (got {name!r})")
            if not all(hasattr(proc, a) for a in ("next_level", "update", "finished")):
                raise ParameterError(
                    f"procedure {name!r} must be a Staircase or Quest (got {type(proc).__name__})"
                )
        as_choice("order", order, ("sequential", "random"))
        if order == "random" and not isinstance(rng, np.random.Generator):
            raise ParameterError(
                f"'rng' must be a numpy.random.Generator when order='random' (got rng={rng!r})"
            )
        procs = dict(procedures)
        own_rng = copy.deepcopy(rng) if order == "random" else None
        pass_, own_rng = _new_pass(procs, order, own_rng)
        self._set(procs, order, own_rng, pass_, ())

    def _set(
        self,
        procs: dict[str, Procedure],
        order: Literal["sequential", "random"],
        rng: np.random.Generator | None,
        pass_: tuple[str, ...],
        history: tuple[InterleavedTrial, ...],
    ) -> None:
        object.__setattr__(self, "_procedures", procs)
        object.__setattr__(self, "_order", order)
        object.__setattr__(self, "_rng", rng)
        object.__setattr__(self, "_pass", pass_)
        object.__setattr__(self, "_history", history)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Interleaved is immutable; use update() (tried to set {name!r})")

    @classmethod
    def from_history(
        cls,
        procedures: Mapping[str, Procedure],
        history: Sequence[InterleavedTrial],
        *,
        order: Literal["sequential", "random"] = "random",
        rng: np.random.Generator | None = None,
    ) -> Interleaved:
        """Rebuild the state after ``history`` [(name, level, response), ...], starting from
        the same initial ``procedures``, ``order`` and ``rng`` (same seed) as the original run.
        Raises ParameterError if the history does not follow that schedule."""
        state = cls(procedures, order=order, rng=rng)
        for i, trial in enumerate(history):
            if isinstance(trial, str | bytes) or not isinstance(trial, Sequence) or len(trial) != 3:
                raise ParameterError(
                    f"'history' items must be (name, level, response) triples "
                    f"(got history[{i}]={trial!r})"
                )
            state = state.update(*trial)
        return state

    def next_trial(self) -> tuple[str, float] | None:
        """(name, level) of the next trial, or None once every procedure has finished."""
        if not self._pass:
            return None
        name = self._pass[0]
        level = self._procedures[name].next_level()
        assert level is not None  # procedures in a pass are unfinished
        return name, level

    def update(self, name: str, level: float, response: bool) -> Interleaved:
        """Return the state after the scheduled trial (``name`` must be the one
        :meth:`next_trial` named) at ``level`` answered ``response`` (True = yes)."""
        if not self._pass:
            raise ProcedureFinishedError(
                f"every procedure has finished after {len(self._history)} trials"
            )
        expected = self._pass[0]
        if name != expected:
            raise ParameterError(
                f"trial {len(self._history)} must run the scheduled procedure {expected!r} "
                f"(got name={name!r}); a rebuilt history needs the original order and seed"
            )
        procs = dict(self._procedures)
        procs[name] = procs[name].update(level, response)
        record = (name, float(level), bool(response))
        pass_, rng = self._pass[1:], self._rng
        if not pass_:
            pass_, rng = _new_pass(procs, self._order, rng)
        new = object.__new__(Interleaved)
        new._set(procs, self._order, rng, pass_, self._history + (record,))
        return new

    @property
    def procedures(self) -> Mapping[str, Procedure]:
        """Current state of each procedure, by name (read-only)."""
        return MappingProxyType(self._procedures)

    def __getitem__(self, name: str) -> Procedure:
        return self._procedures[name]

    @property
    def history(self) -> tuple[InterleavedTrial, ...]:
        return self._history

    @property
    def pending(self) -> tuple[str, ...]:
        """Names still to run in the current pass, next first."""
        return self._pass

    @property
    def finished(self) -> bool:
        return not self._pass

    def estimates(self) -> dict[str, Estimate]:
        """Estimate of every procedure (each must be able to give one)."""
        return {name: proc.estimate() for name, proc in self._procedures.items()}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Interleaved):
            return NotImplemented
        same_rng = (self._rng is None) == (other._rng is None) and (
            self._rng is None
            or _same_state(self._rng.bit_generator.state, other._rng.bit_generator.state)
        )
        return (
            list(self._procedures) == list(other._procedures)
            and self._procedures == other._procedures
            and self._order == other._order
            and self._pass == other._pass
            and self._history == other._history
            and same_rng
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Interleaved(names={list(self._procedures)!r}, order={self._order!r}, "
            f"trials={len(self._history)}, pending={self._pass!r})"
        )


def _new_pass(
    procs: Mapping[str, Procedure],
    order: str,
    rng: np.random.Generator | None,
) -> tuple[tuple[str, ...], np.random.Generator | None]:
    """The next pass over the unfinished procedures, and the generator after drawing it.

    The stored generator is copied before drawing, so no earlier state object sees it move.
    """
    running = [name for name, proc in procs.items() if not proc.finished]
    if order == "sequential" or not running:
        return tuple(running), rng
    assert rng is not None
    rng = copy.deepcopy(rng)
    permutation = rng.permutation(len(running))
    return tuple(running[int(i)] for i in permutation), rng
