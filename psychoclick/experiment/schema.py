"""The protocol schema (pydantic v2): what a protocol file may say, field by field.

Structure and ranges only; the physical checks (f2 > f1, the voltage a set-point needs, the
plate's band) run on the resolved study in :mod:`psychoclick.experiment.checks`, and the
defaults that depend on other fields (f2 = f1 + 0.3 N per condition) are applied once, in
:mod:`psychoclick.experiment.protocol`. The README documents the schema with an annotated
example; ``protocols/paper.yaml`` is the paper's study.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator, model_validator

from psychoclick.device.press_model import PressModel
from psychoclick.device.trial_spec import STIMULUS_PARAMETERS
from psychoclick.physics.finger import FingerLoad
from psychoclick.session.format import REFERENCE_STATISTICS


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ControllerModel(_Strict):
    response_time_s: float = Field(2e-3, gt=0)
    voltage_limit_v: float = Field(150.0, gt=0)
    decoupling: bool = True
    load_compensation: bool = True
    computation_delay: bool = False
    anti_windup: bool = True
    open_loop: bool = False


def _dataclass_model(name: str, cls) -> type[BaseModel]:
    """A strict pydantic model with the fields and defaults of a frozen dataclass."""
    inst = cls()
    return create_model(name, __base__=_Strict,
                        **{f.name: (type(getattr(inst, f.name)), getattr(inst, f.name)) for f in fields(cls)})


FingerModel = _dataclass_model("FingerModel", FingerLoad)
PressModelModel = _dataclass_model("PressModelModel", PressModel)


class DeviceModel(_Strict):
    plate: str | None = Field(None, description="plate file, relative to the protocol; none: the paper's")
    drive_frequency_hz: float = Field(34_200.0, gt=0)
    fidelity: Literal["averaged", "carrier"] = "averaged"
    controller: ControllerModel = ControllerModel()
    finger: FingerModel = FingerModel()  # type: ignore[valid-type]


class ParticipantsModel(_Strict):
    count: int | None = Field(None, ge=1)
    ids: list[str] | None = None
    population: str | dict[str, Any] = "paper"

    @model_validator(mode="after")
    def _count_or_ids(self):
        if self.count is None and self.ids is None:
            raise ValueError("give 'count' or 'ids'")
        if self.count is not None and self.ids is not None and self.count != len(self.ids):
            raise ValueError(f"'count' ({self.count}) and the number of 'ids' ({len(self.ids)}) differ")
        if self.ids is not None and len(set(self.ids)) != len(self.ids):
            raise ValueError("'ids' must be unique")
        return self

    def resolved_ids(self) -> list[str]:
        return list(self.ids) if self.ids is not None else [f"P{i:02d}" for i in range(1, self.count + 1)]


class StimulusModel(_Strict):
    f1_n: float = Field(0.4, gt=0)
    f2_n: float | None = Field(None, gt=0, description="default f1 + 0.3 N")
    release_n: float = Field(0.2, ge=0)
    u_b_m_s: float = Field(0.3, ge=0)
    u_l_m_s: float = Field(0.3, ge=0)
    ellipse_phase_deg: float = 90.0
    inversion_delay_s: float = Field(0.0, ge=0)


Threshold = Literal["f1", "f2", "never"]


class ConditionModel(_Strict):
    bending_on: Threshold = "never"
    longitudinal_on: Threshold = "never"
    invert_bending_at: Threshold = "never"
    catch: bool = False
    f1_n: float | None = Field(None, gt=0)
    f2_n: float | None = Field(None, gt=0)
    release_n: float | None = Field(None, ge=0)
    u_b_m_s: float | None = Field(None, ge=0)
    u_l_m_s: float | None = Field(None, ge=0)
    ellipse_phase_deg: float | None = None
    inversion_delay_s: float | None = Field(None, ge=0)


class ParametricModel(_Strict):
    """Method of constant stimuli: ``condition`` presented at each ``levels`` value of
    ``parameter``; each level becomes a condition named ``{condition}@{level}``."""

    condition: str
    parameter: Literal[STIMULUS_PARAMETERS]  # type: ignore[valid-type]
    levels: list[float] = Field(min_length=2)


class AdaptiveModel(_Strict):
    """Adaptive procedures (staircases, QUEST; psychoclick.experiment.adaptive) on one numeric trial
    parameter of ``condition``, interleaved; a ``catch_condition`` trial every
    ``catch_every`` trials measures false alarms."""

    condition: str
    parameter: Literal[STIMULUS_PARAMETERS]  # type: ignore[valid-type]
    procedures: dict[str, dict[str, Any]] = Field(min_length=1)
    interleave: Literal["random", "sequential"] = "random"
    catch_condition: str | None = None
    catch_every: int | None = Field(None, ge=2)


class DesignModel(_Strict):
    repetitions: int = Field(10, ge=1)
    order: Literal["random", "fullRandom", "sequential"] = "random"
    max_run: int | None = Field(None, ge=1)
    practice: list[str] = []
    parametric: ParametricModel | None = None
    adaptive: AdaptiveModel | None = None

    @model_validator(mode="after")
    def _one_factor(self):
        if self.parametric is not None and self.adaptive is not None:
            raise ValueError("'parametric' and 'adaptive' exclude each other")
        return self


def _reference_field(name: str):
    if name == "n_participants":
        return (int | None, Field(None, ge=1))
    if name == "std_pct":
        return (float | None, Field(None, ge=0))
    return (float | None, Field(None, ge=0, le=100))


#: one row of a reference table: the statistics of session/format.REFERENCE_STATISTICS,
#: the same the report reads
ReferenceRow = create_model("ReferenceRow", __base__=_Strict,
                            **{s: _reference_field(s) for s in REFERENCE_STATISTICS})


class ReferenceModel(_Strict):
    source: str = ""
    table: dict[str, ReferenceRow]


class ProtocolModel(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    description: str = ""
    seed: int = Field(0, ge=0)
    participants: ParticipantsModel
    conditions: dict[str, ConditionModel] = Field(min_length=1)
    design: DesignModel = DesignModel()
    device: DeviceModel = DeviceModel()
    stimulus: StimulusModel = StimulusModel()
    press: PressModelModel | None = None  # type: ignore[valid-type]
    reference: ReferenceModel | None = None

    @field_validator("conditions")
    @classmethod
    def _names(cls, v):
        for k in v:
            if not k or "@" in k or "/" in k:
                raise ValueError(f"condition names must be non-empty without '@' or '/' (got {k!r})")
        return v


