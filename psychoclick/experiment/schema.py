"""The protocol schema (pydantic v2): what a protocol file may say, field by field.

Structure and ranges only; the physical checks (f2 > f1, the voltage a set-point needs, the
plate's band) run on the resolved study in :mod:`psychoclick.experiment.checks`, and the
defaults that depend on other fields (f2 = f1 + 0.3 N per condition) are applied once, in
:mod:`psychoclick.experiment.protocol`. The README documents the schema with an annotated
example and the bounds below as a table; ``protocols/paper.yaml`` is the paper's study.

Every number is finite (:data:`Real`: NaN and +-inf are refused everywhere, and so are
``true``/``false`` and quoted numbers) and every size has an upper bound, so that a
protocol that validates is one a session can run in bounded time and memory.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    create_model,
    field_validator,
    model_validator,
)

from psychoclick.device.press_model import PressModel
from psychoclick.device.trial_spec import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    STIMULUS_PARAMETERS,
    TrialSpec,
)
from psychoclick.names import default_participant_ids, identifier_problem
from psychoclick.participant.population import PRESS_BOUNDS
from psychoclick.physics.controller import SAMPLE_PERIOD_S
from psychoclick.physics.finger import FingerLoad
from psychoclick.record.format import REFERENCE_STATISTICS
from psychoclick.seeds import SEED_LIMIT

#: a finite number (an integer is one too); NaN, +-inf, booleans and strings are refused
Real = Annotated[float, Strict(), AllowInfNan(False)]
Integer = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]

# ------------------------------------------------------------------------------ sizes
MAX_PARTICIPANTS = 1000
MAX_CONDITIONS = 100  # as written in the protocol (a parametric factor adds its levels)
MAX_LEVELS = 100
MAX_REPETITIONS = 1000
MAX_PRACTICE = 100
MAX_PROCEDURES = 16
MAX_BLOCKS = 100
MAX_REPEATS = 100
#: instructions, break and end texts shown to a participant
MAX_TEXT_CHARS = 10_000
#: practice + main (or adaptive) trials of one participant
MAX_TRIALS_PER_PARTICIPANT = 10_000
#: every trial of every participant (the paper's study has 330)
MAX_STUDY_TRIALS = 100_000
MAX_DESCRIPTION_CHARS = 10_000
MAX_PATH_CHARS = 4096
MAX_SEED = SEED_LIMIT - 1


@dataclass(frozen=True)
class Bound:
    """A closed interval [lo, hi], or (lo, hi] with ``lo_open``, in ``unit``."""

    lo: float
    hi: float
    lo_open: bool = False
    unit: str = ""

    def contains(self, value: float) -> bool:
        return (self.lo < value if self.lo_open else self.lo <= value) and value <= self.hi

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{unit}"

    def field(self, default: Any = ..., **kw) -> Any:
        return Field(default, **{"gt" if self.lo_open else "ge": self.lo}, le=self.hi, **kw)


#: the trial parameters a condition sets, a parametric factor varies or an adaptive
#: procedure adapts (u_m_s sets both set-points, f2_minus_f1_n the gap f2 - f1)
PARAMETER_BOUNDS: dict[str, Bound] = {
    "f1_n": Bound(0, 100, lo_open=True, unit="N"),
    "f2_n": Bound(0, 100, lo_open=True, unit="N"),
    "release_n": Bound(0, 100, unit="N"),
    "u_b_m_s": Bound(0, 10, unit="m/s"),
    "u_l_m_s": Bound(0, 10, unit="m/s"),
    "u_m_s": Bound(0, 10, unit="m/s"),
    "ellipse_phase_deg": Bound(-360, 360, unit="deg"),
    "inversion_delay_s": Bound(0, 10, unit="s"),
    "f2_minus_f1_n": Bound(0, 100, lo_open=True, unit="N"),
    "drive_frequency_hz": Bound(0, 1e6, lo_open=True, unit="Hz"),
}
assert set(STIMULUS_PARAMETERS) <= set(PARAMETER_BOUNDS)
VOLTAGE_LIMIT = Bound(0, 1000, lo_open=True, unit="V")
#: at least two DSP periods (the controller's discrete design needs them), at most 1 s
RESPONSE_TIME = Bound(2 * SAMPLE_PERIOD_S, 1.0, unit="s")
#: why a bound is where it is, added to the message when a value breaks it
BOUND_REASONS = {
    "response_time_s": "the discrete PI needs at least two 100 us DSP sample periods",
    "voltage_limit_v": "a piezo drive amplifier's range: at most 1000 V",
}
FINGER_BOUNDS = {"bending_damping_n_s_m_at_1n": Bound(0, 1000, unit="N s/m"),
                 "longitudinal_damping_n_s_m_at_1n": Bound(0, 1000, unit="N s/m"),
                 "force_exponent": Bound(0, 2, lo_open=True)}


def _identifier(kind: str):
    def check(value: str) -> str:
        problem = identifier_problem(kind, value)
        if problem:
            raise ValueError(problem)
        return value
    return AfterValidator(check)


ProtocolName = Annotated[str, _identifier("the protocol name")]
ParticipantId = Annotated[str, _identifier("a participant id")]
ConditionName = Annotated[str, _identifier("a condition name")]
ProcedureName = Annotated[str, _identifier("a procedure name")]
BlockName = Annotated[str, _identifier("a block name")]
#: a reference to a condition by name (checked against the conditions, not the rule)
NameRef = Annotated[str, Field(max_length=64)]


def _stimulus(name: str, default: Any) -> Any:
    return PARAMETER_BOUNDS[name].field(default)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


#: the defaults of a protocol's stimulus and controller are the dataclasses' (one source:
#: TrialSpec's fields and the paper's PI, CONTROLLERS["paper"], which TrialSpec and `press`
#: default to as well); f2's default (f1 + 0.3 N of each condition) is TrialSpec's
_SPEC = {f.name: f.default for f in fields(TrialSpec)}
_PI = CONTROLLERS[DEFAULT_CONTROLLER]


class ControllerModel(_Strict):
    # A protocol without a controller section runs the paper's PI as published
    response_time_s: Real = RESPONSE_TIME.field(_PI.response_time_s)
    voltage_limit_v: Real = VOLTAGE_LIMIT.field(_PI.voltage_limit_v)
    decoupling: Flag = _PI.decoupling
    load_compensation: Flag = _PI.load_compensation
    computation_delay: Flag = _PI.computation_delay
    anti_windup: Flag = _PI.anti_windup
    open_loop: Flag = _SPEC["open_loop"]


def _dataclass_model(name: str, cls, bounds: Mapping[str, Bound]) -> type[BaseModel]:
    """A strict pydantic model with the fields and defaults of a frozen dataclass of
    numbers, each within ``bounds``."""
    inst = cls()
    return create_model(name, __base__=_Strict,
                        **{f.name: (Real, bounds[f.name].field(getattr(inst, f.name)))
                           for f in fields(cls)})


FingerModel = _dataclass_model("FingerModel", FingerLoad, FINGER_BOUNDS)
PressModelModel = _dataclass_model("PressModelModel", PressModel,
                                   {k: Bound(lo, hi) for k, (lo, hi) in PRESS_BOUNDS.items()})


class DeviceModel(_Strict):
    plate: Annotated[str, Field(max_length=MAX_PATH_CHARS)] | None = Field(
        None, description="plate file, relative to the protocol; none: the paper's")
    drive_frequency_hz: Real = _stimulus("drive_frequency_hz", _SPEC["drive_frequency_hz"])
    fidelity: Literal["averaged", "carrier"] = "averaged"
    controller: ControllerModel = ControllerModel()
    finger: FingerModel = FingerModel()  # type: ignore[valid-type]
    #: who runs the trials: the in-process simulation, or a device over the wire protocol
    #: (docs/wire-protocol.md) at ``url``; ``psychoclick run --device URL`` overrides both
    backend: Literal["simulated", "serial"] = "simulated"
    url: Annotated[str, Field(max_length=MAX_PATH_CHARS)] | None = Field(
        None, description="the device's URL (serial:///dev/ttyACM0?baudrate=..., socket://HOST:PORT)")

    @model_validator(mode="after")
    def _url_with_serial(self):
        if self.backend == "serial" and not self.url:
            raise ValueError("'backend: serial' needs the device's 'url'")
        if self.backend == "simulated" and self.url:
            raise ValueError("'url' is for 'backend: serial'")
        if self.url:
            from psychoclick.device.urls import check_device_url
            from psychoclick.errors import DeviceError

            try:  # the URLs run takes (one rule: psychoclick.device.urls)
                check_device_url(self.url)
            except DeviceError as exc:
                raise ValueError(str(exc)) from None
        return self


class ParticipantsModel(_Strict):
    count: Integer | None = Field(None, ge=1, le=MAX_PARTICIPANTS)
    ids: list[ParticipantId] | None = Field(None, min_length=1, max_length=MAX_PARTICIPANTS)
    population: Any = "paper"

    @field_validator("ids")
    @classmethod
    def _unique(cls, v):
        if v is not None:
            twice = sorted({i for i in v if v.count(i) > 1})
            if twice:
                raise ValueError(f"'ids' must be unique ({', '.join(twice)} given more than once)")
        return v

    @field_validator("population")
    @classmethod
    def _population(cls, v):
        if isinstance(v, str) and 0 < len(v) <= MAX_PATH_CHARS or isinstance(v, dict):
            return v
        raise ValueError(f"must be 'paper', a population file (a path of 1 to {MAX_PATH_CHARS} "
                         f"characters) or an inline mapping")

    @model_validator(mode="after")
    def _count_or_ids(self):
        if self.count is None and self.ids is None:
            raise ValueError("give 'count' or 'ids'")
        if self.count is not None and self.ids is not None and self.count != len(self.ids):
            raise ValueError(f"'count' ({self.count}) and the number of 'ids' ({len(self.ids)}) differ")
        return self

    def resolved_ids(self) -> list[str]:
        return list(self.ids) if self.ids is not None else default_participant_ids(self.count)


class StimulusModel(_Strict):
    f1_n: Real = _stimulus("f1_n", _SPEC["f1_n"])
    f2_n: Real | None = _stimulus("f2_n", _SPEC["f2_n"])  # None: TrialSpec's f1 + 0.3 N
    #: f2 given as f1 + this gap (N): it moves with f1 (f2_n, a number, does not)
    f2_minus_f1_n: Real | None = _stimulus("f2_minus_f1_n", None)

    @model_validator(mode="after")
    def _one_f2(self):
        if self.f2_n is not None and self.f2_minus_f1_n is not None:
            raise ValueError("give 'f2_n' or 'f2_minus_f1_n' (f2 = f1 + gap), not both")
        return self
    release_n: Real = _stimulus("release_n", _SPEC["release_n"])
    u_b_m_s: Real = _stimulus("u_b_m_s", _SPEC["u_b_m_s"])
    u_l_m_s: Real = _stimulus("u_l_m_s", _SPEC["u_l_m_s"])
    ellipse_phase_deg: Real = _stimulus("ellipse_phase_deg", _SPEC["ellipse_phase_deg"])
    inversion_delay_s: Real = _stimulus("inversion_delay_s", _SPEC["inversion_delay_s"])


Threshold = Literal["f1", "f2", "never"]


class ConditionModel(_Strict):
    bending_on: Threshold = "never"
    longitudinal_on: Threshold = "never"
    invert_bending_at: Threshold = "never"
    catch: Flag = False
    f1_n: Real | None = _stimulus("f1_n", None)
    f2_n: Real | None = _stimulus("f2_n", None)
    f2_minus_f1_n: Real | None = _stimulus("f2_minus_f1_n", None)
    release_n: Real | None = _stimulus("release_n", None)
    u_b_m_s: Real | None = _stimulus("u_b_m_s", None)
    u_l_m_s: Real | None = _stimulus("u_l_m_s", None)
    ellipse_phase_deg: Real | None = _stimulus("ellipse_phase_deg", None)
    inversion_delay_s: Real | None = _stimulus("inversion_delay_s", None)

    @model_validator(mode="after")
    def _one_f2(self):
        if self.f2_n is not None and self.f2_minus_f1_n is not None:
            raise ValueError("give 'f2_n' or 'f2_minus_f1_n' (f2 = f1 + gap), not both")
        return self


class ParametricModel(_Strict):
    """Method of constant stimuli: ``condition`` presented at each ``levels`` value of
    ``parameter``; each level becomes a condition named ``{condition}@{level}``."""

    condition: NameRef
    parameter: Literal[STIMULUS_PARAMETERS]  # type: ignore[valid-type]
    levels: list[Real] = Field(min_length=2, max_length=MAX_LEVELS)


class AdaptiveModel(_Strict):
    """Adaptive procedures (staircases, QUEST; psychoclick.adaptive) on one numeric trial
    parameter of ``condition``, interleaved; a ``catch_condition`` trial every
    ``catch_every`` trials measures false alarms."""

    condition: NameRef
    parameter: Literal[STIMULUS_PARAMETERS]  # type: ignore[valid-type]
    procedures: dict[ProcedureName, dict[str, Any]] = Field(min_length=1, max_length=MAX_PROCEDURES)
    interleave: Literal["random", "sequential"] = "random"
    catch_condition: NameRef | None = None
    catch_every: Integer | None = Field(None, ge=2, le=MAX_TRIALS_PER_PARTICIPANT)


class CatchModel(_Strict):
    """Catch trials placed at random (psychoclick.experiment.catch): ``rate`` of the trials
    (a fixed design: of each block's), at least ``min_gap`` other trials before each;
    ``condition``: a catch condition (default: the protocol's one)."""

    rate: Real = Field(gt=0, lt=1)
    min_gap: Integer = Field(1, ge=0, le=MAX_TRIALS_PER_PARTICIPANT)
    condition: NameRef | None = None


class RepeatInvalidModel(_Strict):
    """An invalid press's trial is presented again later in its block, at most
    ``max_repeats`` times."""

    max_repeats: Integer = Field(2, ge=1, le=MAX_REPEATS)


#: how often ``repeat_invalid: true`` repeats one trial at most
DEFAULT_MAX_REPEATS = RepeatInvalidModel().max_repeats


class DesignModel(_Strict):
    repetitions: Integer = Field(10, ge=1, le=MAX_REPETITIONS)
    order: Literal["random", "fullRandom", "sequential"] = "random"
    max_run: Integer | None = Field(None, ge=1, le=MAX_TRIALS_PER_PARTICIPANT)
    practice: list[NameRef] = Field([], max_length=MAX_PRACTICE)
    parametric: ParametricModel | None = None
    adaptive: AdaptiveModel | None = None
    #: conditions grouped into named blocks run one after another (a parametric
    #: condition's name stands for all its levels)
    blocks: dict[BlockName, list[NameRef]] | None = Field(None, min_length=1,
                                                          max_length=MAX_BLOCKS)
    block_order: Literal["random", "fixed"] = "random"
    #: counterbalance the blocks (or, without blocks, the conditions, each run as a block)
    #: across participants by a Williams design (psychoclick.experiment.counterbalance)
    counterbalance: Literal["latin-square"] | None = None
    catch: CatchModel | None = None
    repeat_invalid: Flag | RepeatInvalidModel = False
    #: what makes a press invalid (recorded in trials.csv's ``valid``)
    invalid_if: list[Literal["no_f1", "no_f2"]] = Field(["no_f1"], max_length=2)

    @model_validator(mode="after")
    def _one_factor(self):
        if self.parametric is not None and self.adaptive is not None:
            raise ValueError("'parametric' and 'adaptive' exclude each other")
        if self.counterbalance is not None and "block_order" in self.model_fields_set:
            raise ValueError("'block_order' and 'counterbalance' exclude each other (the "
                             "counterbalancing design orders the blocks)")
        return self

    @property
    def max_repeats(self) -> int:
        if isinstance(self.repeat_invalid, RepeatInvalidModel):
            return self.repeat_invalid.max_repeats
        return DEFAULT_MAX_REPEATS if self.repeat_invalid else 0


#: a confidence scale: its lowest and highest rating, one key each ("1-4")
CONFIDENCE_SCALE = re.compile(r"^([0-9])-([0-9])$")


def confidence_scale(text: str) -> tuple[int, int]:
    m = CONFIDENCE_SCALE.match(text)
    lo, hi = int(m.group(1)), int(m.group(2))
    return lo, hi


def _scale(value: str) -> str:
    m = CONFIDENCE_SCALE.match(value)
    if m is None or int(m.group(1)) >= int(m.group(2)):
        raise ValueError("must be LOW-HIGH, two digits with LOW < HIGH, e.g. '1-4' (one key per "
                         "rating)")
    return value


class ResponseModel(_Strict):
    """What the participant answers: yes/no after each press, or which of two intervals
    held the stimulus (2IFC; the other presents ``reference``, default the protocol's catch
    condition); optionally a confidence rating after the answer."""

    task: Literal["yes_no", "2ifc"] = "yes_no"
    reference: NameRef | None = None
    confidence: Annotated[str, AfterValidator(_scale)] | None = None

    @model_validator(mode="before")
    @classmethod
    def _task_alone(cls, data):
        return {"task": data} if isinstance(data, str) else data

    @model_validator(mode="after")
    def _reference_for_2ifc(self):
        if self.reference is not None and self.task != "2ifc":
            raise ValueError("'reference' is the other interval of a 2ifc task")
        return self


Text = Annotated[str, Field(max_length=MAX_TEXT_CHARS)]


class InstructionsModel(_Strict):
    """What the participant reads before the practice, before the main trials, and at the
    end (each a screen; a key continues)."""

    practice: Text | None = None
    main: Text | None = None
    end: Text | None = None


class BreaksModel(_Strict):
    """A break (a screen, a key continues) after every ``every`` main trials and, with
    ``between_blocks``, between blocks."""

    every: Integer | None = Field(None, ge=1, le=MAX_TRIALS_PER_PARTICIPANT)
    between_blocks: Flag = False
    text: Text = "Take a short break. Press a key when you are ready to go on."

    @model_validator(mode="after")
    def _some(self):
        if self.every is None and not self.between_blocks:
            raise ValueError("give 'every' or 'between_blocks: true'")
        return self


def _reference_field(name: str):
    if name == "n_participants":
        return (Integer | None, Field(None, ge=1, le=1_000_000))
    return (Real | None, Field(None, ge=0, le=100))


#: one row of a reference table: the statistics of session/format.REFERENCE_STATISTICS,
#: the same the report reads
ReferenceRow = create_model("ReferenceRow", __base__=_Strict,
                            **{s: _reference_field(s) for s in REFERENCE_STATISTICS})


class ReferenceModel(_Strict):
    source: str = Field("", max_length=MAX_DESCRIPTION_CHARS)
    table: dict[NameRef, ReferenceRow] = Field(max_length=MAX_CONDITIONS * MAX_LEVELS)


class ProtocolModel(_Strict):
    name: ProtocolName
    description: str = Field("", max_length=MAX_DESCRIPTION_CHARS)
    seed: Integer = Field(0, ge=0, le=MAX_SEED)
    participants: ParticipantsModel
    conditions: dict[ConditionName, ConditionModel] = Field(min_length=1, max_length=MAX_CONDITIONS)
    design: DesignModel = DesignModel()
    device: DeviceModel = DeviceModel()
    stimulus: StimulusModel = StimulusModel()
    press: PressModelModel | None = None  # type: ignore[valid-type]
    reference: ReferenceModel | None = None
    response: ResponseModel = ResponseModel()
    instructions: InstructionsModel | None = None
    breaks: BreaksModel | None = None
