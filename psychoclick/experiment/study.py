"""A study as data, and its simulation: participants x planned trials x device x answers.

This is the pure core the session runner, ``replicate`` and ``calibrate`` share. Every
random number comes from one seed through a fixed tree of ``SeedSequence`` spawn keys, so
a trial's randomness depends only on (seed, participant, trial), never on what ran before:

* ``(0, i)``: participant i's parameters and typical press (i = position in the study's
  participant list, so a subset run gives the same people);
* ``(1, i)``: participant i's trial order;
* ``(2, i, t)``: trial t of participant i: its press, the sensor-noise seed, the answer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy loads where it is used: `psychoclick validate` needs none
    import numpy as np

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from psychoclick.adaptive.design import AdaptiveDesign
from psychoclick.device.press_model import PressArrays, PressProfile
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.experiment.design import DesignSettings, PlannedTrial, plan
from psychoclick.participant.model import Participant
from psychoclick.participant.population import Population
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters
from psychoclick.seeds import SEED_LIMIT

SEED_BITS = SEED_LIMIT  # device seeds: rng.integers(2**63)


@dataclass(frozen=True, kw_only=True)
class Study:
    """What a protocol resolves to."""

    name: str
    conditions: Mapping[str, TrialSpec]
    design: DesignSettings
    participant_ids: tuple[str, ...]
    population: Population
    seed: int
    #: for parametric designs: the varied parameter and each condition's level
    stimulus_parameter: str | None = None
    stimulus_levels: Mapping[str, float] = field(default_factory=dict)
    #: an adaptive design, or None
    adaptive: AdaptiveDesign | None = None
    #: the simulated plate and finger (the protocol's device): what replications run on
    plate: PlateParameters = field(default_factory=PlateParameters)
    finger: FingerLoad = field(default_factory=FingerLoad)

    def simulated_device(self):
        """The simulated device of this study (the protocol's plate and finger)."""
        from psychoclick.device.simulated import SimulatedDevice

        return SimulatedDevice(plate=self.plate, finger=self.finger)

    def participant_index(self, pid: str) -> int:
        return self.participant_ids.index(pid)


@dataclass(frozen=True, kw_only=True)
class TrialDraw:
    """The random inputs of one trial (seed-tree node (2, i, t))."""

    planned: PlannedTrial
    spec: TrialSpec
    press: PressProfile
    device_seed: int
    answer_u: float


def participants(study: Study, ids: Sequence[str] | None = None) -> list[Participant]:
    """The participants ``ids`` (default: all), each from its node (0, i)."""
    import numpy as np

    ids = list(ids or study.participant_ids)
    return study.population.draw(ids, [np.random.SeedSequence(study.seed, spawn_key=(0, i))
                                       for i in map(study.participant_index, ids)])


@dataclass(frozen=True, kw_only=True, eq=False)
class DrawArrays:
    """The random inputs of many trials as arrays, one row per trial: the batch form of
    :class:`TrialDraw` (same numbers), in the order of :func:`trial_draws` participant by
    participant."""

    person: np.ndarray  # index into the participant list drawn for
    planned: tuple[PlannedTrial, ...]
    condition: np.ndarray  # index into the study's conditions, in their order
    is_practice: np.ndarray
    presses: PressArrays
    device_seed: np.ndarray  # int64, in [0, 2^63)
    answer_u: np.ndarray

    def __len__(self) -> int:
        return self.person.size


def participant_normals(study: Study, ids: Sequence[str] | None = None) -> np.ndarray:
    """(P, 4) the standard normals that make each participant (the first four draws of node
    (0, i), :meth:`Population.draw`), without building the participants."""
    from psychoclick.seedtree import keys_array, trial_streams  # compiled: loaded when drawn

    idx = [study.participant_index(pid) for pid in (ids or study.participant_ids)]
    z, _, _ = trial_streams(study.seed, keys_array([(0, i) for i in idx]))
    return z


def draw_arrays(study: Study, people: Sequence[Participant]) -> DrawArrays:
    """Every trial of ``people``: the plan from node (1, i), then press, device seed and
    answer uniform from node (2, i, t), drawn for all trials at once by
    :func:`psychoclick.seedtree.trial_streams` (numpy's own algorithms, compiled)."""
    import numpy as np

    from psychoclick.seedtree import keys_array, trial_streams  # compiled: loaded when drawn

    names = list(study.conditions)
    person, planned, keys = [], [], []
    for j, p in enumerate(people):
        i = study.participant_index(p.id)
        order_rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(1, i)))
        for pt in plan(study.design, order_rng):
            person.append(j)
            planned.append(pt)
            keys.append((2, i, pt.trial_index))
    z, device_seed, answer_u = trial_streams(study.seed, keys_array(keys))
    person_arr = np.array(person, dtype=np.int64)
    typical = np.array([(p.press.peak_force_n, p.press.press_rate_n_s, p.press.hold_s,
                         p.press.release_rate_n_s) for p in people], dtype=np.float64
                       ).reshape(-1, 4)[person_arr]
    presses = study.population.press.presses(typical, z)
    return DrawArrays(person=person_arr, planned=tuple(planned),
                      condition=np.array([names.index(pt.condition) for pt in planned],
                                         dtype=np.int64),
                      is_practice=np.array([pt.is_practice for pt in planned], dtype=bool),
                      presses=presses, device_seed=device_seed, answer_u=answer_u)


def trial_draws(study: Study, participant: Participant) -> list[TrialDraw]:
    """The trials of one participant: node (1, i) orders them, node (2, i, t) draws trial
    t's press (``rng.standard_normal(4)`` around the typical press), device seed
    (``rng.integers(2**63)``) and answer uniform (``rng.random()``), in that order."""
    d = draw_arrays(study, [participant])
    return [TrialDraw(planned=pt, spec=study.conditions[pt.condition], press=d.presses.profile(j),
                      device_seed=int(d.device_seed[j]), answer_u=float(d.answer_u[j]))
            for j, pt in enumerate(d.planned)]


def answer(participant: Participant, draw: TrialDraw, result) -> tuple[bool, float]:
    p = participant.p_yes(result.features)
    return draw.answer_u < p, p
