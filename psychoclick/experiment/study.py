"""A study as data, and its simulation: participants x planned trials x device x answers.

This is the pure core the session runner, ``replicate`` and ``calibrate`` share. Every
random number comes from one seed through a fixed tree of ``SeedSequence`` spawn keys, so
a trial's randomness depends only on (seed, participant, trial), never on what ran before:

* ``(0, i)``: participant i's parameters and typical press (i = position in the study's
  participant list, so a subset run gives the same people);
* ``(1, i)``: participant i's trial order;
* ``(2, i, t)``: trial t of participant i: its press, the sensor-noise seed, the answer;
* ``(2, i, t, k)``: interval k (1 or 2) of a two-interval (2IFC) trial t: its press and
  sensor-noise seed (the answer uniform stays node (2, i, t)'s);
* ``(3, i, t)``: which interval of 2IFC trial t holds the condition's stimulus;
* ``(4, i)``: participant i's order of the blocks (a random block order);
* ``(5, i)``: where participant i's catch trials go (:mod:`psychoclick.experiment.catch`);
* ``(6, 0)`` and ``(6, 1, c)``: the counterbalancing design's labelling and the rows of the
  c-th group of participants (:mod:`psychoclick.experiment.counterbalance`);
* ``(7, i, t)``: where the repeat of participant i's invalid trial t goes
  (:mod:`psychoclick.experiment.sequence`).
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
from psychoclick.experiment.design import DesignSettings, PlannedTrial, participant_plan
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
    #: what a participant answers: yes/no after each press, or which of two intervals
    #: held the stimulus ("2ifc"), the other interval presenting ``reference_condition``
    task: str = "yes_no"
    reference_condition: str | None = None
    #: a confidence rating after each answer, on the scale (lowest, highest), or None
    confidence: tuple[int, int] | None = None

    @property
    def two_interval(self) -> bool:
        return self.task == "2ifc"

    def simulated_device(self):
        """The simulated device of this study (the protocol's plate and finger)."""
        from psychoclick.device.simulated import SimulatedDevice

        return SimulatedDevice(plate=self.plate, finger=self.finger)

    def participant_index(self, pid: str) -> int:
        return self.participant_ids.index(pid)


@dataclass(frozen=True, kw_only=True)
class IntervalDraw:
    """One press of a trial: what the device runs, the simulated finger, the noise seed."""

    spec: TrialSpec
    press: PressProfile
    device_seed: int


@dataclass(frozen=True, kw_only=True)
class TrialDraw:
    """The random inputs of one trial (seed-tree node (2, i, t)). A 2IFC trial has two
    presses: ``spec``, ``press`` and ``device_seed`` are the stimulus interval's (node
    (2, i, t, s), s = ``stimulus_interval``), ``reference`` the other's (node (2, i, t, 3 - s))."""

    planned: PlannedTrial
    spec: TrialSpec
    press: PressProfile
    device_seed: int
    answer_u: float
    reference: IntervalDraw | None = None
    stimulus_interval: int | None = None

    @property
    def stimulus(self) -> IntervalDraw:
        return IntervalDraw(spec=self.spec, press=self.press, device_seed=self.device_seed)

    @property
    def intervals(self) -> tuple[IntervalDraw, ...]:
        """The presses in the order they are presented (one for a yes/no trial)."""
        if self.reference is None:
            return (self.stimulus,)
        pair = (self.stimulus, self.reference)
        return pair if self.stimulus_interval == 1 else pair[::-1]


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


    if study.two_interval:
        from psychoclick.errors import ParameterError

        raise ParameterError(f"{study.name}: a two-interval (2IFC) study runs two presses per "
                             f"trial; the batch simulation (replicate, power, calibrate) draws "
                             f"yes/no trials only")
    return _draw_arrays(study, people)


def _draw_arrays(study: Study, people: Sequence[Participant]) -> DrawArrays:
    import numpy as np

    from psychoclick.seedtree import keys_array, trial_streams  # compiled: loaded when drawn

    names = list(study.conditions)
    person, planned, keys = [], [], []
    for j, p in enumerate(people):
        i = study.participant_index(p.id)
        for pt in participant_plan(study.design, study.seed, i):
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
    d = _draw_arrays(study, [participant])
    i = study.participant_index(participant.id)
    draws = [TrialDraw(planned=pt, spec=study.conditions[pt.condition], press=d.presses.profile(j),
                       device_seed=int(d.device_seed[j]), answer_u=float(d.answer_u[j]))
             for j, pt in enumerate(d.planned)]
    if study.two_interval:
        draws = [with_intervals(study, participant, i, draw) for draw in draws]
    return draws


def _node_draws(study: Study, participant: Participant, key: tuple[int, ...]
                ) -> tuple[PressProfile, int, float]:
    """(press, device seed, uniform) of one node, in that order (as trial_streams draws)."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=key))
    press = study.population.press.press(participant.press, rng)
    return press, int(rng.integers(SEED_BITS)), float(rng.random())


def draw_at(study: Study, participant: Participant, i: int, planned: PlannedTrial,
            spec: TrialSpec) -> TrialDraw:
    """Trial ``planned.trial_index`` of the ``i``-th participant presenting ``spec``: node
    (2, i, t) (and for a 2IFC study its intervals' nodes), one trial at a time: the same
    numbers as :func:`trial_draws` draws for a whole plan."""
    press, device_seed, answer_u = _node_draws(study, participant, (2, i, planned.trial_index))
    draw = TrialDraw(planned=planned, spec=spec, press=press, device_seed=device_seed,
                     answer_u=answer_u)
    return with_intervals(study, participant, i, draw) if study.two_interval else draw


def stimulus_interval(study: Study, i: int, t: int) -> int:
    """Which interval (1 or 2) of 2IFC trial t of participant i holds the stimulus: node
    (3, i, t)."""
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(3, i, t)))
    return 1 + int(rng.integers(2))


def with_intervals(study: Study, participant: Participant, i: int, draw: TrialDraw) -> TrialDraw:
    """A 2IFC trial from its yes/no draw: the stimulus in interval s (node (3, i, t)), the
    reference condition in the other, each press from its own node (2, i, t, k); the answer
    uniform stays node (2, i, t)'s."""
    from dataclasses import replace

    t = draw.planned.trial_index
    s = stimulus_interval(study, i, t)
    stim_press, stim_seed, _ = _node_draws(study, participant, (2, i, t, s))
    ref_press, ref_seed, _ = _node_draws(study, participant, (2, i, t, 3 - s))
    reference = IntervalDraw(spec=study.conditions[study.reference_condition], press=ref_press,
                             device_seed=ref_seed)
    return replace(draw, press=stim_press, device_seed=stim_seed, reference=reference,
                   stimulus_interval=s)


def answer(participant: Participant, draw: TrialDraw, result) -> tuple[bool | int, float]:
    """The participant model's answer and its probability: yes/no and P(yes); for a 2IFC
    trial (``result`` a :class:`~psychoclick.experiment.intervals.TwoIntervalResult`) the
    interval named (1 or 2) and P(correct), the probability of naming the stimulus's."""
    if draw.reference is not None:
        p = participant.p_correct(result.stimulus.features, result.reference.features)
        s = draw.stimulus_interval
        return (s if draw.answer_u < p else 3 - s), p
    p = participant.p_yes(result.features)
    return draw.answer_u < p, p
