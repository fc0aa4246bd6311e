"""A protocol file, loaded once into one resolved, frozen object.

:func:`validate_file` reads the YAML (with the line of every value), checks it against the
schema (:mod:`psychoclick.experiment.schema`), *resolves* it (plate and population files
read, the f2 default and every other default applied, conditions expanded into their trial
specs, adaptive procedures parsed) and runs the physical checks on that resolved object
(:mod:`psychoclick.experiment.checks`). The result, a :class:`ResolvedProtocol`, is what a
session runs: :meth:`ResolvedProtocol.study` builds the study, :meth:`ResolvedProtocol.device`
the simulated device, and :meth:`ResolvedProtocol.to_yaml` writes the resolved protocol
(every condition with every stimulus field explicit, the population inlined), which loads
back to the same trial specs (tested), so a session's ``protocol.yaml`` is all it needs.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

from psychoclick.adaptive.design import AdaptiveDesign, config_level
from psychoclick.device.press_model import PressModel
from psychoclick.device.trial_spec import Condition, TrialSpec, apply_level
from psychoclick.errors import ParameterError, PlateFileError, ProtocolError
from psychoclick.experiment.checks import (
    Issue,
    ResolvedCondition,
    design_issues,
    line_of,
    physical_issues,
    size_issues,
    validate_schema,
)
from psychoclick.experiment.design import DesignSettings
from psychoclick.experiment.schema import (
    PARAMETER_BOUNDS,
    ConditionModel,
    ProtocolModel,
    confidence_scale,
)
from psychoclick.experiment.study import Study
from psychoclick.participant.population import (
    PAPER_POPULATION_FILE,
    Population,
    load_population,
    population_from_dict,
)
from psychoclick.physics.controller import ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters, load_plate
from psychoclick.yaml_lines import Loc, load_yaml_with_lines, parse_value

#: the stimulus fields a condition may override (the rest of TrialSpec comes from the device)
STIMULUS_FIELDS = ("f1_n", "f2_n", "release_n", "u_b_m_s", "u_l_m_s", "ellipse_phase_deg",
                   "inversion_delay_s")
_CONTROLLER_FIELDS = {f.name for f in fields(ControllerSettings)}


@dataclass(frozen=True, kw_only=True)
class ResolvedProtocol:
    """A valid protocol with everything it refers to read and every default applied."""

    path: Path
    sha256: str
    model: ProtocolModel
    plate: PlateParameters
    finger: FingerLoad
    population: Population
    conditions: Mapping[str, TrialSpec]  # runnable conditions, parametric levels expanded
    levels: Mapping[str, float]  # condition -> level of the parametric factor
    design: DesignSettings
    adaptive: AdaptiveDesign | None
    reference: Mapping[str, Mapping[str, float]]
    warnings: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def participant_ids(self) -> tuple[str, ...]:
        m = self.model.participants
        return tuple(m.ids) if m.ids is not None else tuple(f"P{i:02d}" for i in range(1, m.count + 1))

    def study(self, *, seed: int | None = None) -> Study:
        """The study this protocol defines (the protocol's seed unless ``seed``)."""
        par, ad = self.model.design.parametric, self.adaptive
        response = self.model.response
        return Study(name=self.name, conditions=self.conditions, design=self.design,
                     participant_ids=self.participant_ids, population=self.population,
                     seed=self.model.seed if seed is None else seed,
                     stimulus_parameter=par.parameter if par else ad.parameter if ad else None,
                     stimulus_levels=self.levels, adaptive=ad, plate=self.plate,
                     finger=self.finger, task=response.task,
                     reference_condition=reference_condition(self.model),
                     confidence=(confidence_scale(response.confidence)
                                 if response.confidence else None))

    @property
    def device_url(self) -> str | None:
        """The protocol's device: None for the simulation, else its URL."""
        return self.model.device.url if self.model.device.backend == "serial" else None

    def device(self, url: str | None = None):
        """The device this protocol runs on: ``url`` (e.g. ``psychoclick run --device``), else
        the protocol's ``device.url``, else the simulated plate and finger."""
        from psychoclick.device.backends import open_backend

        return open_backend(url or self.device_url, plate=self.plate, finger=self.finger)

    def to_yaml(self, *, seed: int, plate_file: str | None = None) -> str:
        """The resolved protocol: every default filled in, every condition with every
        stimulus field explicit (f2 included), the population inlined, the seed used. With
        ``plate_file``, ``device.plate`` names that copy of the plate."""
        d = self.model.model_dump(mode="json")
        d["seed"] = seed
        d["stimulus"] = _explicit(_stimulus_values(self.model, None))
        for name, cm in self.model.conditions.items():
            d["conditions"][name].pop("f2_minus_f1_n", None)  # written out as f2_n
            d["conditions"][name].update(_explicit(_stimulus_values(self.model, cm)))
        d["participants"]["population"] = self.population.to_dict()
        d["press"] = None  # inlined into the population's press model
        d["device"]["plate"] = plate_file
        # the defaults that name a condition, named: what the session presents is explicit
        if self.model.response.task == "2ifc":
            d["response"]["reference"] = reference_condition(self.model)
        if self.model.design.catch is not None:
            d["design"]["catch"]["condition"] = self.design.catch.condition
        if self.model.design.counterbalance is not None:
            del d["design"]["block_order"]  # the counterbalancing design orders the blocks
        if d.get("reference"):
            d["reference"]["table"] = {c: {k: v for k, v in row.items() if v is not None}
                                       for c, row in d["reference"]["table"].items()}
        return (f"# resolved from {self.path} (sha256 {self.sha256})\n"
                + yaml.safe_dump(d, sort_keys=False))


# ------------------------------------------------------------------------ resolution


def _stimulus_values(model: ProtocolModel, cm: ConditionModel | None) -> dict[str, Any]:
    """The stimulus of one condition (or of the shared block, ``cm`` None): the condition's
    own values over the shared ones. f2 is the condition's own (``f2_n``, or f1 +
    ``f2_minus_f1_n``), else the shared block's (likewise: a gap is added to *this*
    condition's f1); one that neither gives stays None, so that TrialSpec applies its one
    default: f1 + 0.3 N of this condition's f1 (an explicit shared f2 stays what it says)."""
    kw = model.stimulus.model_dump()
    gap = kw.pop("f2_minus_f1_n")
    if cm is not None:
        kw.update({k: getattr(cm, k) for k in STIMULUS_FIELDS if getattr(cm, k) is not None})
        if cm.f2_n is not None or cm.f2_minus_f1_n is not None:
            gap = cm.f2_minus_f1_n
    if gap is not None:
        kw["f2_n"] = kw["f1_n"] + gap
    return kw


def _explicit(kw: dict[str, Any]) -> dict[str, Any]:
    """The stimulus values with f2 written out: TrialSpec's default where none is given."""
    if kw["f2_n"] is None:
        kw = {**kw, "f2_n": TrialSpec(f1_n=kw["f1_n"], release_n=0.0).f2_n}
    return kw


def _spec_error_loc(message: str, base: Loc, cm: ConditionModel) -> Loc:
    """Where a trial-spec rule points in the file: the condition's own field if it sets one
    involved, else the shared stimulus block."""
    for key in ("f2_n", "release_n", "f1_n", "u_b_m_s", "u_l_m_s", "inversion_delay_s"):
        if f"'{key}'" in message:
            own = getattr(cm, key, None) is not None or (key == "f2_n" and cm.f1_n is not None)
            return base + (key,) if own else ("stimulus", key)
    return base


def _resolve_conditions(model: ProtocolModel) -> dict[str, ResolvedCondition]:
    ctrl = model.device.controller
    settings = ControllerSettings(**{k: v for k, v in ctrl.model_dump().items()
                                     if k in _CONTROLLER_FIELDS})
    par = model.design.parametric
    out: dict[str, ResolvedCondition] = {}
    for name, cm in model.conditions.items():
        base: Loc = ("conditions", name)
        try:
            cond = Condition(name=name, bending_on=cm.bending_on, longitudinal_on=cm.longitudinal_on,
                             invert_bending_at=cm.invert_bending_at, catch=cm.catch)
        except ParameterError:
            # an inversion before the bending starts: physical_issues reports it at its line;
            # without the inversion the other checks of this condition still run
            cond = Condition(name=name, bending_on=cm.bending_on, longitudinal_on=cm.longitudinal_on,
                             catch=cm.catch)
        common = dict(condition=cond, controller=settings, open_loop=ctrl.open_loop,
                      fidelity=model.device.fidelity,
                      drive_frequency_hz=model.device.drive_frequency_hz)
        kw = _stimulus_values(model, cm)
        try:
            spec = TrialSpec(**common, **kw)
        except ParameterError as exc:
            try:
                probe = TrialSpec(**common, **{**kw, "f2_n": None, "release_n": 0.0})
            except ParameterError:
                probe = None
            out[name] = ResolvedCondition(name=name, source=name, model=cm, loc=base, spec=None,
                                          error=str(exc), probe=probe,
                                          error_loc=_spec_error_loc(str(exc), base, cm))
            continue
        if par is None or par.condition != name:
            out[name] = ResolvedCondition(name=name, source=name, model=cm, loc=base, spec=spec)
            continue
        bound = PARAMETER_BOUNDS[par.parameter]
        for k, level in enumerate(par.levels):
            lname = f"{name}@{level:g}"
            loc = ("design", "parametric", "levels", k)
            common = dict(name=lname, source=name, model=cm, loc=base, parameter=par.parameter,
                          level_loc=loc)
            if not bound.contains(level):
                out[lname + f"#{k}"] = ResolvedCondition(
                    **common, spec=None, error_loc=loc,
                    error=f"must be {bound.describe()} for {par.parameter} (got {level!r})")
                continue
            if lname in out:
                first = out[lname].level_loc[-1]
                out[lname + f"#{k}"] = ResolvedCondition(
                    **common, spec=None, error_loc=loc,
                    error=f"levels must differ: {level!r} names the same condition {lname!r} as "
                          f"design.parametric.levels.{first} (got {par.levels[first]!r} and {level!r})")
                continue
            try:
                lspec = apply_level(spec, par.parameter, level)
                lspec = replace(lspec, condition=replace(cond, name=lname))
                out[lname] = ResolvedCondition(**common, spec=lspec)
            except ParameterError as exc:
                out[lname] = ResolvedCondition(**common, spec=None, error=str(exc), error_loc=loc)
    return out


def _adaptive_extremes(model: ProtocolModel, resolved: Mapping[str, ResolvedCondition],
                       skip: set[str]) -> dict[str, ResolvedCondition]:
    """The condition of each adaptive procedure at its ``min_value`` and ``max_value``: a
    procedure's levels stay between them, and every check is monotone in the level (a
    set-point's voltage, f2 > f1 > release), so checking both ends checks every level a
    session can present. Not runnable conditions: checked, never planned."""
    ad = model.design.adaptive
    out: dict[str, ResolvedCondition] = {}
    if ad is None:
        return out
    for name, cfg in ad.procedures.items():
        cond = cfg.get("condition", ad.condition)
        rc = resolved.get(cond) if isinstance(cond, str) else None
        if name in skip or rc is None or rc.spec is None:
            continue
        for key in ("min_value", "max_value"):
            level = cfg.get(key)
            if isinstance(level, bool) or not isinstance(level, int | float) \
                    or not math.isfinite(level):
                continue  # the procedure's own parser reports it
            loc = ("design", "adaptive", "procedures", name, key)
            common = dict(name=f"{cond} ({name} {key})", source=cond, model=rc.model, loc=rc.loc,
                          parameter=ad.parameter, level_loc=loc)
            try:
                out[f"{name}.{key}"] = ResolvedCondition(
                    **common, spec=apply_level(rc.spec, ad.parameter, config_level(cfg, float(level))))
            except ParameterError as exc:
                out[f"{name}.{key}"] = ResolvedCondition(**common, spec=None, error=str(exc),
                                                         error_loc=loc)
    return out


def _population(path: Path, model: ProtocolModel) -> Population:
    pop = model.participants.population
    if isinstance(pop, dict):
        return population_from_dict(pop, source="")  # the issue's loc names where it is
    if pop == "paper":
        return load_population(PAPER_POPULATION_FILE)
    return load_population(_relative(path, pop))


def _relative(path: Path, ref: str) -> Path:
    p = Path(ref)
    return p if p.is_absolute() else path.parent / p


def catch_conditions(model: ProtocolModel) -> list[str]:
    return [n for n, cm in model.conditions.items() if cm.catch]


def catch_condition(model: ProtocolModel) -> str | None:
    """The condition of ``design.catch``: the one it names, else the protocol's only catch
    condition (None: there is no rule, or no single catch condition to default to)."""
    rule = model.design.catch
    if rule is None:
        return None
    if rule.condition is not None:
        return rule.condition
    catch = catch_conditions(model)
    return catch[0] if len(catch) == 1 else None


def reference_condition(model: ProtocolModel) -> str | None:
    """A 2IFC task's reference: the one ``response.reference`` names, else the protocol's
    only catch condition (nothing happens in it)."""
    response = model.response
    if response.task != "2ifc":
        return None
    if response.reference is not None:
        return response.reference
    catch = catch_conditions(model)
    return catch[0] if len(catch) == 1 else None


def _expand(model: ProtocolModel, name: str) -> list[str]:
    """A condition's runnable names: a parametric condition stands for its levels."""
    par = model.design.parametric
    if par is not None and name == par.condition:
        return [f"{name}@{lv:g}" for lv in par.levels]
    return [name]


def _design(model: ProtocolModel, names: list[str]) -> DesignSettings:
    from psychoclick.experiment.design import CatchRule

    dm = model.design
    par = dm.parametric
    practice = list(dm.practice)
    if par is not None:
        # a practice trial of the parametric condition runs at its strongest level
        practice = [f"{p}@{max(par.levels):g}" if p == par.condition else p for p in practice]
    catch = None
    if dm.catch is not None:
        catch = CatchRule(condition=catch_condition(model), rate=dm.catch.rate,
                          min_gap=dm.catch.min_gap)
    # what is presented as a condition of its own: not the catch trials a rule places, not
    # a 2IFC task's reference (it is the other interval of every trial)
    skip = {catch.condition if catch else None, reference_condition(model)}
    blocks = ()
    if dm.blocks:
        blocks = tuple((b, tuple(n for c in conds for n in _expand(model, c)))
                       for b, conds in dm.blocks.items())
    return DesignSettings(conditions=tuple(n for n in names if n not in skip),
                          repetitions=dm.repetitions, order=dm.order, max_run=dm.max_run,
                          practice=tuple(practice), blocks=blocks,
                          block_order="latin-square" if dm.counterbalance else dm.block_order,
                          catch=catch, invalid_if=tuple(dm.invalid_if),
                          max_repeats=dm.max_repeats)


def _adaptive(model: ProtocolModel, skip: set[str]
              ) -> tuple[AdaptiveDesign | None, list[tuple[Loc, str]]]:
    """The adaptive design with each procedure parsed once, and the (loc, message) of each
    procedure that cannot be built; the ``skip`` ones (already reported) are not parsed."""
    ad = model.design.adaptive
    if ad is None:
        return None, []
    from psychoclick.adaptive import procedure_from_config  # scipy: only when needed

    procedures, problems = {}, []
    for name, cfg in ad.procedures.items():
        if name in skip:
            continue
        try:
            procedures[name] = procedure_from_config({k: v for k, v in cfg.items() if k != "condition"})
        except (ParameterError, TypeError, ValueError) as exc:
            problems.append((("design", "adaptive", "procedures", name), str(exc)))
    if problems or skip:
        return None, problems
    return AdaptiveDesign(
        condition=ad.condition, parameter=ad.parameter, interleave=ad.interleave,
        procedures=procedures,
        procedure_conditions={n: cfg.get("condition", ad.condition) for n, cfg in ad.procedures.items()},
        catch_condition=ad.catch_condition, catch_every=ad.catch_every), []


# --------------------------------------------------------------------------- loading


def parse_overrides(items: list[str] | None) -> dict[str, object]:
    """``["stimulus.f2_n=0.5", ...]`` -> {"stimulus.f2_n": 0.5} (values parsed as YAML, by
    the rules of a protocol file: ``1e-3`` is a number)."""
    out: dict[str, object] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ProtocolError(f"--set {item!r}: expected FIELD.PATH=VALUE, e.g. stimulus.f2_n=0.5")
        out[key.strip()] = parse_value(value, where=f"--set {key.strip()}")
    return out


def _apply_overrides(data: dict, overrides: Mapping[str, object]) -> None:
    for key, value in overrides.items():
        node = data
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ProtocolError(f"--set {key}: {p!r} is not a mapping in the protocol")
        node[parts[-1]] = value


def validate_file(path: str | Path, *, overrides: Mapping[str, object] | None = None
                  ) -> tuple[ResolvedProtocol | None, list[str], list[str]]:
    """(resolved protocol or None, errors, warnings); each error and warning a
    ``FILE:LINE: field.path: rule (got VALUE)`` line. ``overrides``
    ({"stimulus.f2_n": 0.5, ...}) are applied before validation."""
    path = Path(path)
    try:
        data, lines = load_yaml_with_lines(path)
        if overrides and isinstance(data, dict):
            _apply_overrides(data, overrides)
    except ProtocolError as exc:
        return None, list(exc.issues) or [str(exc)], []
    if not isinstance(data, dict):
        return None, [f"{path}:1: a protocol must be a mapping of keys (name, participants, "
                      f"conditions, ...); got {type(data).__name__}"], []
    model, issues = validate_schema(data, lines)
    resolved = None
    if model is not None:
        resolved, more = _resolve(path, model, lines)
        issues += more
    issues = list({(i.loc, i.message): i for i in issues}.values())
    errors = [i.format(path) for i in issues if i.severity == "error"]
    warnings = [i.format(path) for i in issues if i.severity == "warning"]
    if errors or resolved is None:
        return None, errors, warnings
    return replace(resolved, warnings=tuple(warnings)), [], warnings


def _resolve(path: Path, model: ProtocolModel, lines) -> tuple[ResolvedProtocol | None, list[Issue]]:
    issues: list[Issue] = []

    def issue(loc: Loc, message: str) -> None:
        issues.append(Issue(line=line_of(lines, loc), loc=loc, message=message))

    plate = PlateParameters()
    if model.device.plate:
        try:
            plate = load_plate(_relative(path, model.device.plate))
        except PlateFileError as exc:
            issue(("device", "plate"), str(exc))
    finger = None
    try:
        finger = FingerLoad(**model.device.finger.model_dump())
    except ParameterError as exc:
        issue(("device", "finger"), str(exc))
    population = None
    try:
        population = _population(path, model)
    except ParameterError as exc:
        issue(("participants", "population"), str(exc))
    if population is not None and model.press is not None:
        try:
            population = replace(population, press=PressModel(**model.press.model_dump()))
        except ParameterError as exc:
            issue(("press",), str(exc))
            population = None
    conditions = _resolve_conditions(model)
    more, skip = size_issues(model, lines, len(conditions))
    issues += more
    adaptive, problems = _adaptive(model, skip)
    for loc, message in problems:
        issue(loc, message)
    unparsed = skip | {loc[3] for loc, _ in problems}  # each problem once: not probed again
    checked = {**conditions, **_adaptive_extremes(model, conditions, unparsed)}
    issues += physical_issues(model, lines, plate, checked,
                              population.press if population is not None else None)
    issues += design_issues(model, lines)
    if any(i.severity == "error" for i in issues) or population is None or finger is None:
        return None, issues
    specs = {n: rc.spec for n, rc in conditions.items()}
    par = model.design.parametric
    levels = {f"{par.condition}@{lv:g}": lv for lv in par.levels} if par else {}
    try:
        design = _design(model, list(specs))
    except ParameterError as exc:
        issue(("design",), str(exc))
        return None, issues
    ref = model.reference
    reference = ({c: {k: v for k, v in row.model_dump().items() if v is not None}
                  for c, row in ref.table.items()} if ref else {})
    resolved = ResolvedProtocol(
        path=path, sha256=hashlib.sha256(path.read_bytes()).hexdigest(), model=model,
        plate=plate, finger=finger, population=population, conditions=specs, levels=levels,
        design=design, adaptive=adaptive, reference=reference, warnings=())
    return resolved, issues


def load_protocol(path: str | Path, *, overrides: Mapping[str, object] | None = None
                  ) -> ResolvedProtocol:
    """Validate and resolve; raise ProtocolError with every error (one per line) if invalid."""
    resolved, errors, _ = validate_file(path, overrides=overrides)
    if resolved is None:
        raise ProtocolError("\n".join(errors), issues=errors)
    return resolved


def load_study(path: str | Path, *, seed: int | None = None,
               overrides: Mapping[str, object] | None = None) -> tuple[Study, dict]:
    """(Study, reference table) of a protocol file; raises ProtocolError if invalid."""
    resolved = load_protocol(path, overrides=overrides)
    return resolved.study(seed=seed), dict(resolved.reference)
