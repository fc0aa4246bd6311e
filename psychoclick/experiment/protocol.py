"""Protocol files: a study as YAML, validated (pydantic v2) with file:line errors.

A protocol names the participants and their population, the conditions (device
behaviour), the design (repetitions, randomisation, practice, an optional parametric
factor), the device (plate, drive frequency, controller, fidelity), the press model, the
seed and an optional reference table. :func:`validate_file` reports every problem at once,
each as ``FILE:LINE: field.path: message (got VALUE)``; :func:`load_study` turns a valid
protocol into a :class:`~psychoclick.experiment.study.Study`. The README documents the schema with
an annotated example; ``protocols/paper.yaml`` is the paper's study.
"""

from __future__ import annotations

import difflib
import hashlib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from psychoclick.device.press_model import PressModel
from psychoclick.device.trial_spec import Condition, TrialSpec
from psychoclick.errors import ParameterError, PlateFileError, ProtocolError
from psychoclick.experiment.design import DesignSettings
from psychoclick.experiment.study import Study
from psychoclick.experiment.yaml_lines import Loc, load_yaml_with_lines
from psychoclick.participant.population import (
    PAPER_POPULATION_FILE,
    Population,
    load_population,
    population_from_dict,
)
from psychoclick.physics.controller import ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters, load_plate

STIMULUS_PARAMETERS = ("u_b_m_s", "u_l_m_s", "u_m_s", "f2_minus_f1_n", "ellipse_phase_deg",
                       "drive_frequency_hz", "f1_n", "inversion_delay_s")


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
    from pydantic import create_model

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


class ReferenceRow(_Strict):
    median_pct: float | None = Field(None, ge=0, le=100)
    std_pct: float | None = Field(None, ge=0)
    mean_pct: float | None = Field(None, ge=0, le=100)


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


# ---------------------------------------------------------------------------- issues


@dataclass(frozen=True, kw_only=True)
class Issue:
    """One problem: where (line, field path), which rule, what value."""

    line: int | None
    loc: Loc
    message: str
    value: Any = None
    severity: Literal["error", "warning"] = "error"

    def format(self, path: Path) -> str:
        where = f"{path}:{self.line}" if self.line else f"{path}"
        field = ".".join(str(p) for p in self.loc) or "(top level)"
        got = "" if self.value is None else f" (got {self.value!r})"
        tag = "" if self.severity == "error" else "warning: "
        return f"{where}: {tag}{field}: {self.message}{got}"


def _line(lines: dict[Loc, int], loc: Loc) -> int | None:
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return lines.get(())


def _model_at(loc: Loc) -> type[BaseModel] | None:
    """The pydantic model that holds the field at ``loc`` (for did-you-mean)."""
    model: Any = ProtocolModel
    for part in loc:
        if model is None:
            return None
        if isinstance(part, int):
            continue
        if isinstance(model, type) and issubclass(model, BaseModel):
            f = model.model_fields.get(part)
            if f is None:
                return None
            model = _unwrap(f.annotation)
        elif model is dict:
            model = None
        else:
            model = _dict_value(model) if part else None
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _unwrap(tp):
    origin = get_origin(tp)
    if origin is dict:
        return ("dict", get_args(tp)[1])
    if origin is not None:
        for a in get_args(tp):
            if isinstance(a, type) and issubclass(a, BaseModel):
                return a
            if get_origin(a) is dict:
                return ("dict", get_args(a)[1])
    return tp


def _dict_value(model):
    if isinstance(model, tuple) and model[0] == "dict":
        return _unwrap(model[1])
    return None


def _pydantic_issues(exc: ValidationError, lines) -> list[Issue]:
    out = []
    for e in exc.errors():
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        loc = tuple(p for p in loc if p not in ("str", "dict[str,any]", "list[str]", "int", "float"))
        if e["type"] == "extra_forbidden":
            key = loc[-1]
            parent = _model_at(loc[:-1])
            names = list(parent.model_fields) if parent else []
            near = difflib.get_close_matches(str(key), names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else (f"; allowed: {', '.join(names)}" if names else "")
            out.append(Issue(line=_line(lines, loc), loc=loc, message=f"unknown key {key!r}{hint}"))
            continue
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        value = e.get("input")
        if isinstance(value, dict | list):
            value = None
        out.append(Issue(line=_line(lines, loc), loc=loc, message=msg, value=value))
    return out


# ------------------------------------------------------------------- physical checks


def _spec_kwargs(model: ProtocolModel, cond: ConditionModel) -> dict:
    kw = model.stimulus.model_dump()
    for k in kw:
        v = getattr(cond, k)
        if v is not None:
            kw[k] = v
    return kw


def _needed_voltage(plate: PlateParameters, u_m_s: float, mode: int, f_hz: float) -> float:
    m = plate.modes[mode]
    return abs(u_m_s / m.steady_velocity(1.0, f_hz))


def _validate_repairing(data: dict, lines) -> tuple[ProtocolModel | None, list[Issue]]:
    """Validate; on errors, drop the offending entries (defaults take their place) and
    validate again, so the physical checks still run and every error is reported at once."""
    import copy

    issues: list[Issue] = []
    work = copy.deepcopy(data)
    for _ in range(4):
        try:
            return ProtocolModel.model_validate(work), issues
        except ValidationError as exc:
            new = _pydantic_issues(exc, lines)
            seen = {i.loc for i in issues}
            issues += [i for i in new if i.loc not in seen]
            removed = False
            for e in exc.errors():
                loc = [p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-"))]
                removed |= _drop(work, loc)
            if not removed:
                break
    return None, issues


def _drop(data, loc) -> bool:
    node = data
    for p in loc[:-1]:
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
        else:
            return False
    last = loc[-1] if loc else None
    if isinstance(node, dict) and last in node:
        del node[last]
        return True
    if isinstance(node, list) and isinstance(last, int) and last < len(node):
        del node[last]
        return True
    return False


def _physical_issues(model: ProtocolModel, lines, plate: PlateParameters | None) -> list[Issue]:
    out: list[Issue] = []
    conds = expand_conditions(model)
    names = set(model.conditions)
    for k, p in enumerate(model.design.practice):
        if p not in names:
            near = difflib.get_close_matches(p, sorted(names), n=1)
            out.append(Issue(line=_line(lines, ("design", "practice", k)), loc=("design", "practice", k),
                             message="names no condition" + (f"; did you mean {near[0]!r}?" if near else ""),
                             value=p))
    par = model.design.parametric
    if par and par.condition not in model.conditions:
        out.append(Issue(line=_line(lines, ("design", "parametric", "condition")),
                         loc=("design", "parametric", "condition"), message="names no condition",
                         value=par.condition))
    ad = model.design.adaptive
    if ad is not None:
        from psychoclick.experiment.adaptive import procedure_from_config

        for key in ("condition", "catch_condition"):
            v = getattr(ad, key)
            if v is not None and v not in model.conditions:
                out.append(Issue(line=_line(lines, ("design", "adaptive", key)),
                                 loc=("design", "adaptive", key), message="names no condition", value=v))
        if ad.catch_every and not ad.catch_condition:
            out.append(Issue(line=_line(lines, ("design", "adaptive", "catch_every")),
                             loc=("design", "adaptive", "catch_every"),
                             message="needs 'catch_condition'", value=ad.catch_every))
        for name, cfg in ad.procedures.items():
            loc = ("design", "adaptive", "procedures", name)
            own = cfg.get("condition") if isinstance(cfg, dict) else None
            if own is not None and own not in model.conditions:
                out.append(Issue(line=_line(lines, loc + ("condition",)), loc=loc + ("condition",),
                                 message="names no condition", value=own))
            try:
                procedure_from_config({k: v for k, v in cfg.items() if k != "condition"})
            except (ParameterError, TypeError, ValueError) as exc:
                out.append(Issue(line=_line(lines, loc), loc=loc, message=str(exc)))
    f = model.device.drive_frequency_hz
    if plate is not None:
        lo, hi = plate.band_hz()
        if not lo <= f <= hi:
            out.append(Issue(line=_line(lines, ("device", "drive_frequency_hz")),
                             loc=("device", "drive_frequency_hz"),
                             message=f"outside the plate's band {lo:.0f}-{hi:.0f} Hz (both modes "
                                     f"within two bandwidths)", value=f))
    vmax = model.device.controller.voltage_limit_v
    for name, (cm, kw) in conds.items():
        base = ("conditions", name.split("@")[0])
        f1, f2 = kw["f1_n"], kw["f2_n"] if kw["f2_n"] is not None else kw["f1_n"] + 0.3
        if f2 <= f1:
            own = cm.f1_n is not None or cm.f2_n is not None
            loc = base + ("f2_n",) if own else ("stimulus", "f2_n")
            out.append(Issue(line=_line(lines, loc), loc=loc,
                             message=f"'f2_n' must be greater than 'f1_n' (got f1_n={f1}, f2_n={f2})"))
        if kw["release_n"] >= f1:
            out.append(Issue(line=_line(lines, base + ("release_n",)) or _line(lines, ("stimulus", "release_n")),
                             loc=base + ("release_n",), message=f"'release_n' must be below 'f1_n' (f1_n={f1})",
                             value=kw["release_n"]))
        if cm.invert_bending_at != "never":
            rank = {"f1": 1, "f2": 2, "never": 3}
            if rank[cm.bending_on] >= rank[cm.invert_bending_at]:
                out.append(Issue(line=_line(lines, base + ("invert_bending_at",)),
                                 loc=base + ("invert_bending_at",),
                                 message=f"must come after 'bending_on' ({cm.bending_on!r})",
                                 value=cm.invert_bending_at))
        fd = kw.get("drive_frequency_hz", f)
        if plate is not None and 0 < fd:
            for mode, key, on in ((0, "u_b_m_s", cm.bending_on), (1, "u_l_m_s", cm.longitudinal_on)):
                if on == "never":
                    continue
                need = _needed_voltage(plate, kw[key], mode, fd)
                loc = base + (key,) if getattr(cm, key) is not None else ("stimulus", key)
                line = _line(lines, loc)
                if need > vmax:
                    out.append(Issue(line=line, loc=loc, value=kw[key], message=(
                        f"needs {need:.0f} V at {fd:.0f} Hz, more than the {vmax:g} V limit "
                        f"(device.controller.voltage_limit_v)")))
                elif need > 0.6 * vmax:
                    out.append(Issue(line=line, loc=loc, value=kw[key], severity="warning", message=(
                        f"needs {need:.0f} V of the {vmax:g} V limit without a finger; a press "
                        f"adds damping and may saturate the drive")))
        if f2 - f1 < 0.05 and f2 > f1:
            out.append(Issue(line=_line(lines, base), loc=base + ("f2_n",), severity="warning",
                             message=f"f2 - f1 = {f2 - f1:.3f} N: the inversion follows f1 by a few ms, "
                                     f"before the 2 ms response has settled"))
        if max(kw["u_b_m_s"], kw["u_l_m_s"]) > 1.0:
            out.append(Issue(line=_line(lines, base), loc=base, severity="warning",
                             message="a set-point above 1 m/s (4.7 um at 34 kHz) is far beyond the "
                                     "paper's 0.3 m/s"))
    if not any(cm.catch for cm, _ in conds.values()):
        out.append(Issue(line=_line(lines, ("conditions",)), loc=("conditions",), severity="warning",
                         message="no catch condition (catch: true): false alarms cannot be measured"))
    if model.device.controller.open_loop:
        out.append(Issue(line=_line(lines, ("device", "controller", "open_loop")),
                         loc=("device", "controller", "open_loop"), severity="warning",
                         message="open loop: a finger's damping lowers the amplitudes unchecked"))
    n = model.participants.count or len(model.participants.ids or [])
    if n < 5:
        out.append(Issue(line=_line(lines, ("participants",)), loc=("participants",), severity="warning",
                         message=f"{n} participant(s): within-subject tests have little power"))
    return out


def expand_conditions(model: ProtocolModel) -> dict[str, tuple[ConditionModel, dict]]:
    """Condition name -> (model, resolved stimulus kwargs), the parametric factor expanded."""
    out: dict[str, tuple[ConditionModel, dict]] = {}
    par = model.design.parametric
    for name, cm in model.conditions.items():
        kw = _spec_kwargs(model, cm)
        kw["drive_frequency_hz"] = model.device.drive_frequency_hz
        if par is not None and par.condition == name:
            for level in par.levels:
                k2 = dict(kw)
                _apply_level(k2, par.parameter, level)
                out[f"{name}@{level:g}"] = (cm, k2)
        else:
            out[name] = (cm, kw)
    return out


def _apply_level(kw: dict, parameter: str, level: float) -> None:
    if parameter == "u_m_s":
        kw["u_b_m_s"] = kw["u_l_m_s"] = level
    elif parameter == "f2_minus_f1_n":
        kw["f2_n"] = kw["f1_n"] + level
    else:
        kw[parameter] = level


# -------------------------------------------------------------------------- loading


@dataclass(frozen=True, kw_only=True)
class LoadedProtocol:
    path: Path
    model: ProtocolModel
    warnings: tuple[str, ...]
    sha256: str


def _resolve(path: Path, ref: str) -> Path:
    p = Path(ref)
    return p if p.is_absolute() else path.parent / p


def parse_overrides(items: list[str] | None) -> dict[str, object]:
    """``["stimulus.f2_n=0.5", ...]`` -> {"stimulus.f2_n": 0.5} (values parsed as YAML)."""
    out: dict[str, object] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ProtocolError(f"--set {item!r}: expected FIELD.PATH=VALUE, e.g. stimulus.f2_n=0.5")
        out[key.strip()] = yaml.safe_load(value)
    return out


def _apply_overrides(data: dict, overrides: dict[str, object]) -> None:
    for key, value in overrides.items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ProtocolError(f"--set {key}: {p!r} is not a mapping in the protocol")
        node[parts[-1]] = value


def validate_file(path: str | Path, *, overrides: dict[str, object] | None = None
                  ) -> tuple[LoadedProtocol | None, list[str], list[str]]:
    """(protocol or None, errors, warnings); errors are formatted ``FILE:LINE: ...`` lines.
    ``overrides`` ({"stimulus.f2_n": 0.5, ...}) are applied before validation."""
    path = Path(path)
    try:
        data, lines = load_yaml_with_lines(path)
        if overrides and isinstance(data, dict):
            _apply_overrides(data, overrides)
    except ProtocolError as exc:
        return None, [str(exc)], []
    if not isinstance(data, dict):
        return None, [f"{path}:1: a protocol must be a mapping of keys (name, participants, "
                      f"conditions, ...); got {type(data).__name__}"], []
    issues: list[Issue] = []
    model, structural = _validate_repairing(data, lines)
    issues += structural
    plate = None
    if model is not None:
        if model.device.plate:
            try:
                plate = load_plate(_resolve(path, model.device.plate))
            except PlateFileError as exc:
                issues.append(Issue(line=_line(lines, ("device", "plate")), loc=("device", "plate"),
                                    message=str(exc)))
        else:
            plate = PlateParameters()
        pop = model.participants.population
        try:
            _population(path, pop)
        except ParameterError as exc:
            issues.append(Issue(line=_line(lines, ("participants", "population")),
                                loc=("participants", "population"), message=str(exc)))
        issues += _physical_issues(model, lines, plate)
        if model.design.parametric is None:
            for c in (model.reference.table if model.reference else {}):
                if c not in model.conditions:
                    issues.append(Issue(line=_line(lines, ("reference", "table", c)),
                                        loc=("reference", "table", c), message="names no condition",
                                        severity="warning"))
    issues = list({(i.loc, i.message): i for i in issues}.values())
    errors = [i.format(path) for i in issues if i.severity == "error"]
    warnings = [i.format(path) for i in issues if i.severity == "warning"]
    if errors:
        return None, errors, warnings
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    return LoadedProtocol(path=path, model=model, warnings=tuple(warnings), sha256=sha), [], warnings


def _population(path: Path, pop: str | dict) -> Population:
    if isinstance(pop, dict):
        return population_from_dict(pop, source=f"{path}: participants.population")
    if pop == "paper":
        return load_population(PAPER_POPULATION_FILE)
    return load_population(_resolve(path, pop))


def load_protocol(path: str | Path, *, overrides: dict[str, object] | None = None) -> LoadedProtocol:
    """Validate; raise ProtocolError with every error (one per line) if invalid."""
    loaded, errors, _ = validate_file(path, overrides=overrides)
    if loaded is None:
        raise ProtocolError("\n".join(errors), issues=errors)
    return loaded


def to_study(loaded: LoadedProtocol, *, seed: int | None = None,
             participant_ids: list[str] | None = None) -> Study:
    m = loaded.model
    ctrl = m.device.controller
    settings = ControllerSettings(response_time_s=ctrl.response_time_s,
                                  voltage_limit_v=ctrl.voltage_limit_v, decoupling=ctrl.decoupling,
                                  load_compensation=ctrl.load_compensation,
                                  computation_delay=ctrl.computation_delay, anti_windup=ctrl.anti_windup)
    specs = {}
    for name, (cm, kw) in expand_conditions(m).items():
        cond = Condition(name=name, bending_on=cm.bending_on, longitudinal_on=cm.longitudinal_on,
                         invert_bending_at=cm.invert_bending_at, catch=cm.catch)
        specs[name] = TrialSpec(condition=cond, controller=settings, open_loop=ctrl.open_loop,
                                fidelity=m.device.fidelity, **kw)
    par = m.design.parametric
    levels = {}
    practice = list(m.design.practice)
    if par is not None:
        levels = {f"{par.condition}@{lv:g}": lv for lv in par.levels}
        # a practice trial of the parametric condition runs at its strongest level
        practice = [f"{p}@{max(par.levels):g}" if p == par.condition else p for p in practice]
    adaptive = None
    if m.design.adaptive is not None:
        from psychoclick.experiment.adaptive_trials import AdaptiveDesign

        ad = m.design.adaptive
        adaptive = AdaptiveDesign(condition=ad.condition, parameter=ad.parameter,
                                  procedures=ad.procedures, interleave=ad.interleave,
                                  catch_condition=ad.catch_condition, catch_every=ad.catch_every)
    population = _population(loaded.path, m.participants.population)
    if m.press is not None:
        population = replace(population, press=PressModel(**m.press.model_dump()))
    ids = m.participants.resolved_ids()
    if participant_ids:
        unknown = [p for p in participant_ids if p not in ids]
        if unknown:
            raise ProtocolError(f"unknown participant(s) {unknown}; the protocol has {ids[0]}..{ids[-1]}")
    return Study(
        name=m.name, conditions=specs,
        design=DesignSettings(conditions=tuple(specs), repetitions=m.design.repetitions,
                              order=m.design.order, max_run=m.design.max_run, practice=tuple(practice)),
        participant_ids=tuple(ids), population=population,
        seed=m.seed if seed is None else seed,
        stimulus_parameter=(par.parameter if par else
                            m.design.adaptive.parameter if m.design.adaptive else None),
        stimulus_levels=levels, adaptive=adaptive,
    )


def device_for(loaded: LoadedProtocol):
    from psychoclick.device.simulated import SimulatedDevice

    m = loaded.model
    plate = load_plate(_resolve(loaded.path, m.device.plate)) if m.device.plate else PlateParameters()
    return SimulatedDevice(plate=plate, finger=FingerLoad(**m.device.finger.model_dump()))


def reference_table(loaded: LoadedProtocol) -> dict:
    ref = loaded.model.reference
    if ref is None:
        return {}
    return {c: {k: v for k, v in row.model_dump().items() if v is not None} for c, row in ref.table.items()}


def load_study(path: str | Path, *, seed: int | None = None,
               overrides: dict[str, object] | None = None) -> tuple[Study, dict]:
    """(Study, reference table) of a protocol file; raises ProtocolError if invalid."""
    loaded = load_protocol(path, overrides=overrides)
    return to_study(loaded, seed=seed), reference_table(loaded)


def resolved_yaml(loaded: LoadedProtocol, *, seed: int) -> str:
    """The protocol with every default filled in (and the seed used), as YAML."""
    d = loaded.model.model_dump(mode="json")
    d["seed"] = seed
    if d.get("reference"):
        d["reference"]["table"] = {c: {k: v for k, v in row.items() if v is not None}
                                   for c, row in d["reference"]["table"].items()}
    if d["stimulus"]["f2_n"] is None:
        d["stimulus"]["f2_n"] = d["stimulus"]["f1_n"] + 0.3
    return (f"# resolved from {loaded.path} (sha256 {loaded.sha256})\n"
            + yaml.safe_dump(d, sort_keys=False))


