"""Checking a protocol: every problem at once, each with its file line, field path, rule and
value (``FILE:LINE: field.path: rule (got VALUE)``).

Two passes: the schema (:mod:`psychoclick.experiment.schema`, translated from pydantic's
errors, with did-you-mean for unknown keys) and the physical checks, which run on the
*resolved* trial specs (:func:`physical_issues`), the very objects a session runs, so that
``validate`` and ``run`` cannot disagree.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel, ValidationError

from psychoclick.device.trial_spec import TrialSpec
from psychoclick.experiment.schema import ConditionModel, ProtocolModel
from psychoclick.experiment.yaml_lines import Loc
from psychoclick.physics.plate import PlateParameters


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


def line_of(lines: dict[Loc, int], loc: Loc) -> int | None:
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
            out.append(Issue(line=line_of(lines, loc), loc=loc, message=f"unknown key {key!r}{hint}"))
            continue
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        value = e.get("input")
        if isinstance(value, dict | list):
            value = None
        out.append(Issue(line=line_of(lines, loc), loc=loc, message=msg, value=value))
    return out


def validate_schema(data: dict, lines) -> tuple[ProtocolModel | None, list[Issue]]:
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


def _needed_voltage(plate: PlateParameters, u_m_s: float, mode: int, f_hz: float) -> float:
    m = plate.modes[mode]
    return abs(u_m_s / m.steady_velocity(1.0, f_hz))


@dataclass(frozen=True, kw_only=True)
class ResolvedCondition:
    """One runnable condition (a parametric level is one): the protocol entry it comes from,
    where it sits in the file, and its trial spec, or why it cannot be built."""

    name: str
    source: str
    model: ConditionModel
    loc: Loc
    spec: TrialSpec | None
    error: str | None = None
    error_loc: Loc = ()
    #: when ``spec`` cannot be built: the same condition with its thresholds repaired, so
    #: that the other checks still run and every error is reported at once
    probe: TrialSpec | None = None


def physical_issues(model: ProtocolModel, lines: Mapping[Loc, int], plate: PlateParameters,
                    conditions: Mapping[str, ResolvedCondition]) -> list[Issue]:
    """What the schema cannot see: names that refer to nothing, thresholds in the wrong
    order, set-points the drive cannot reach, and warnings for settings that make a study
    weak or meaningless. ``conditions`` are the resolved ones a session would run."""
    out: list[Issue] = []

    def issue(loc: Loc, message: str, value: Any = None, severity: str = "error") -> None:
        out.append(Issue(line=line_of(lines, loc), loc=loc, message=message, value=value,
                         severity=severity))

    names = set(model.conditions)
    for k, p in enumerate(model.design.practice):
        if p not in names:
            near = difflib.get_close_matches(p, sorted(names), n=1)
            issue(("design", "practice", k),
                  "names no condition" + (f"; did you mean {near[0]!r}?" if near else ""), p)
    par = model.design.parametric
    if par and par.condition not in model.conditions:
        issue(("design", "parametric", "condition"), "names no condition", par.condition)
    ad = model.design.adaptive
    if ad is not None:
        for key in ("condition", "catch_condition"):
            v = getattr(ad, key)
            if v is not None and v not in model.conditions:
                issue(("design", "adaptive", key), "names no condition", v)
        if ad.catch_every and not ad.catch_condition:
            issue(("design", "adaptive", "catch_every"), "needs 'catch_condition'", ad.catch_every)
        for name, cfg in ad.procedures.items():
            loc = ("design", "adaptive", "procedures", name)
            own = cfg.get("condition") if isinstance(cfg, dict) else None
            if own is not None and own not in model.conditions:
                issue(loc + ("condition",), "names no condition", own)
    f = model.device.drive_frequency_hz
    lo, hi = plate.band_hz()
    if not lo <= f <= hi:
        issue(("device", "drive_frequency_hz"),
              f"outside the plate's band {lo:.0f}-{hi:.0f} Hz (both modes within two bandwidths)", f)
    vmax = model.device.controller.voltage_limit_v
    for rc in conditions.values():
        cm, base = rc.model, rc.loc
        spec = rc.spec
        if spec is None:
            issue(rc.error_loc or base, rc.error or "cannot be built")
            if rc.probe is None:
                continue
            spec = rc.probe
        if cm.invert_bending_at != "never":
            rank = {"f1": 1, "f2": 2, "never": 3}
            if rank[cm.bending_on] >= rank[cm.invert_bending_at]:
                issue(base + ("invert_bending_at",), f"must come after 'bending_on' ({cm.bending_on!r})",
                      cm.invert_bending_at)
        fd = spec.drive_frequency_hz
        for mode, key, on in ((0, "u_b_m_s", cm.bending_on), (1, "u_l_m_s", cm.longitudinal_on)):
            if on == "never":
                continue
            u = getattr(spec, key)
            need = _needed_voltage(plate, u, mode, fd)
            loc = base + (key,) if getattr(cm, key) is not None else ("stimulus", key)
            if need > vmax:
                issue(loc, f"needs {need:.0f} V at {fd:.0f} Hz, more than the {vmax:g} V limit "
                           f"(device.controller.voltage_limit_v)", u)
            elif need > 0.6 * vmax:
                issue(loc, f"needs {need:.0f} V of the {vmax:g} V limit without a finger; a press "
                           f"adds damping and may saturate the drive", u, "warning")
        gap = spec.f2_n - spec.f1_n
        if gap < 0.05:
            issue(base + ("f2_n",), f"f2 - f1 = {gap:.3f} N: the inversion follows f1 by a few ms, "
                                    f"before the 2 ms response has settled", severity="warning")
        if max(spec.u_b_m_s, spec.u_l_m_s) > 1.0:
            issue(base, "a set-point above 1 m/s (4.7 um at 34 kHz) is far beyond the paper's "
                        "0.3 m/s", severity="warning")
    if not any(cm.catch for cm in model.conditions.values()):
        issue(("conditions",), "no catch condition (catch: true): false alarms cannot be measured",
              severity="warning")
    if model.device.controller.open_loop:
        issue(("device", "controller", "open_loop"),
              "open loop: a finger's damping lowers the amplitudes unchecked", severity="warning")
    n = model.participants.count or len(model.participants.ids or [])
    if n < 5:
        issue(("participants",), f"{n} participant(s): within-subject tests have little power",
              severity="warning")
    if model.design.parametric is None:
        for c in (model.reference.table if model.reference else {}):
            if c not in model.conditions:
                issue(("reference", "table", c), "names no condition", severity="warning")
    return out
