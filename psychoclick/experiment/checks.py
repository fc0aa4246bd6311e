"""Checking a protocol: every problem at once, each with its file line, field path, rule and
value (``FILE:LINE: field.path: rule (got VALUE)``).

Three passes: the schema (:mod:`psychoclick.experiment.schema`, translated from pydantic's
errors, with did-you-mean for unknown keys, one line per field), the sizes
(:func:`size_issues`: trials per participant and per study, a ``max_run`` some order keeps,
each adaptive procedure capped and kept within its parameter's bounds) and the physical
checks, which run on the *resolved* trial specs (:func:`physical_issues`), the very objects
a session runs, so that ``validate`` and ``run`` cannot disagree.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel, ValidationError

from psychoclick.adaptive.design import config_level
from psychoclick.device.press_model import PressModel
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.experiment.design import max_run_feasible
from psychoclick.experiment.schema import (
    BOUND_REASONS,
    MAX_STUDY_TRIALS,
    MAX_TRIALS_PER_PARTICIPANT,
    PARAMETER_BOUNDS,
    ConditionModel,
    ProtocolModel,
)
from psychoclick.physics.plate import PlateParameters
from psychoclick.yaml_lines import Loc, format_loc, shown_path


@dataclass(frozen=True, kw_only=True)
class Issue:
    """One problem: where (line, field path), which rule, what value."""

    line: int | None
    loc: Loc
    message: str
    value: Any = None
    severity: Literal["error", "warning"] = "error"

    def format(self, path: Path) -> str:
        where = f"{shown_path(path)}:{self.line}" if self.line else shown_path(path)
        field = format_loc(self.loc)
        shown = repr(self.value)
        if len(shown) > 60:  # a 1 MiB string is not repeated in the message
            shown = shown[:57] + "..."
        got = "" if self.value is None else f" (got {shown})"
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


_BOUND_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def _clean_loc(loc) -> Loc:
    # pydantic marks a dict key's error with a trailing "[key]" and a validator's with
    # "function-..."; the file's path is the key itself
    return tuple(p for p in loc if p != "[key]"
                 and not (isinstance(p, str) and p.startswith("function-")))


def _pydantic_issues(exc: ValidationError, lines) -> list[Issue]:
    out: dict[Loc, Issue] = {}
    for e in exc.errors():
        loc = _clean_loc(e["loc"])
        if e["type"] == "extra_forbidden":
            key = loc[-1]
            parent = _model_at(loc[:-1])
            names = list(parent.model_fields) if parent else []
            near = difflib.get_close_matches(str(key), names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else (f"; allowed: {', '.join(names)}" if names else "")
            out[loc] = Issue(line=line_of(lines, loc), loc=loc, message=f"unknown key {key!r}{hint}")
            continue
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if e["type"] in _BOUND_ERRORS and loc and loc[-1] in BOUND_REASONS:
            msg += f" ({BOUND_REASONS[loc[-1]]})"
        value = e.get("input")
        if isinstance(value, dict | list):
            value = None
        if loc in out:  # one line per field: the alternatives of one rule joined
            prev = out[loc]
            out[loc] = Issue(line=prev.line, loc=loc, message=f"{prev.message}, or {msg}", value=value)
            continue
        out[loc] = Issue(line=line_of(lines, loc), loc=loc, message=msg, value=value)
    return list(out.values())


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
            # an error at, above or below a field already reported comes from dropping it
            # (an emptied list, a missing section): the first report is the problem
            issues += [i for i in _pydantic_issues(exc, lines)
                       if not any(_nested(i.loc, j.loc) for j in issues)]
            removed = False
            # the last list items first, so that the indices of the others still hold
            for loc in sorted({_clean_loc(e["loc"]) for e in exc.errors()}, key=_sort_key,
                              reverse=True):
                removed |= _drop(work, list(loc))
            if not removed:
                break
    return None, issues


def _nested(a: Loc, b: Loc) -> bool:
    n = min(len(a), len(b))
    return a[:n] == b[:n]


def _sort_key(loc: Loc):
    return [(0, p, "") if isinstance(p, int) else (1, 0, str(p)) for p in loc]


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
    #: a parametric level or an adaptive procedure's extreme: the varied parameter and
    #: where its value is written (the set-point and band checks point there)
    parameter: str | None = None
    level_loc: Loc | None = None


#: which stimulus fields a varied parameter sets (drive_frequency_hz moves both voltages)
_SETS = {"u_b_m_s": {"u_b_m_s"}, "u_l_m_s": {"u_l_m_s"}, "u_m_s": {"u_b_m_s", "u_l_m_s"},
         "drive_frequency_hz": {"u_b_m_s", "u_l_m_s"}, "f1_n": {"f1_n", "f2_n"},
         "f2_minus_f1_n": {"f2_n"}}


def plausible_press_limit_n(press: PressModel) -> float:
    """The force no press plausibly reaches: the peak-force median times exp(3 sigma),
    sigma the spread between and within participants combined (99.87 % of presses peak
    below it)."""
    sigma = math.hypot(press.peak_force_between_sigma, press.peak_force_within_sigma)
    return press.peak_force_median_n * math.exp(3 * sigma)


def physical_issues(model: ProtocolModel, lines: Mapping[Loc, int], plate: PlateParameters,
                    conditions: Mapping[str, ResolvedCondition],
                    press: PressModel | None = None) -> list[Issue]:
    """What the schema cannot see: names that refer to nothing, thresholds in the wrong
    order, set-points the drive cannot reach, thresholds no press reaches (with ``press``,
    the population's press model), and warnings for settings that make a study weak or
    meaningless. ``conditions`` are the resolved ones a session would run."""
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
    band = f"outside the plate's band {lo:.0f}-{hi:.0f} Hz (both modes within two bandwidths)"
    if not lo <= f <= hi:
        issue(("device", "drive_frequency_hz"), band, f)
    vmax = model.device.controller.voltage_limit_v
    reach = plausible_press_limit_n(press) if press is not None else math.inf
    for rc in conditions.values():
        cm, base = rc.model, rc.loc
        spec = rc.spec
        if spec is None:
            issue(rc.error_loc or base, rc.error or "cannot be built")
            if rc.probe is None:
                continue
            spec = rc.probe
        varied = _SETS.get(rc.parameter or "", set())

        def where(key: str, own: bool, rc=rc, varied=varied) -> Loc:
            if key in varied and rc.level_loc is not None:
                return rc.level_loc
            return rc.loc + (key,) if own else ("stimulus", key)

        if cm.invert_bending_at != "never":
            rank = {"f1": 1, "f2": 2, "never": 3}
            if rank[cm.bending_on] >= rank[cm.invert_bending_at]:
                issue(base + ("invert_bending_at",), f"must come after 'bending_on' ({cm.bending_on!r})",
                      cm.invert_bending_at)
        fd = spec.drive_frequency_hz
        if rc.parameter == "drive_frequency_hz" and rc.level_loc and not lo <= fd <= hi:
            issue(rc.level_loc, band, fd)
            continue
        for mode, key, on in ((0, "u_b_m_s", cm.bending_on), (1, "u_l_m_s", cm.longitudinal_on)):
            if on == "never":
                continue
            u = getattr(spec, key)
            need = _needed_voltage(plate, u, mode, fd)
            loc = where(key, getattr(cm, key) is not None)
            if need > vmax:
                issue(loc, f"needs {need:.0f} V at {fd:.0f} Hz, more than the {vmax:g} V limit "
                           f"(device.controller.voltage_limit_v)", u)
            elif need > 0.6 * vmax:
                issue(loc, f"needs {need:.0f} V of the {vmax:g} V limit without a finger; a press "
                           f"adds damping and may saturate the drive", u, "warning")
        gap = spec.f2_n - spec.f1_n
        uses_both = {"f1", "f2"} <= {cm.bending_on, cm.longitudinal_on, cm.invert_bending_at}
        if gap < 0.05:
            issue(base + ("f2_n",), f"f2 - f1 = {gap:.3f} N: the inversion follows f1 by a few ms, "
                                    f"before the 2 ms response has settled", severity="warning")
        elif uses_both and gap < PAPER_MIN_GAP_N - 1e-9:
            issue(base + ("f2_n",), f"f2 - f1 = {gap:.3g} N is below the smallest gap the paper "
                                    f"used ({PAPER_MIN_GAP_N:g} N: f1 0.4 N, f2 0.7 N), where the "
                                    f"participant model is calibrated (an f2_n given as a number "
                                    f"does not move with f1; f2_minus_f1_n does)",
                  severity="warning")
        if max(spec.u_b_m_s, spec.u_l_m_s) > 1.0:
            issue(base, "a set-point above 1 m/s (4.7 um at 34 kHz) is far beyond the paper's "
                        "0.3 m/s", severity="warning")
        uses_f2 = "f2" in (cm.bending_on, cm.longitudinal_on, cm.invert_bending_at)
        for key, used, what in (("f1_n", True, "every trial would be flagged no_f1"),
                                ("f2_n", uses_f2, "its f2 events would never happen")):
            force = getattr(spec, key)
            if used and force > reach:
                issue(where(key, getattr(cm, key) is not None or (key == "f2_n" and cm.f1_n is not None)),
                      f"{key[:2]} = {force:g} N is above any plausible press (the press model's "
                      f"peak force {press.peak_force_median_n:g} N x exp(3 sigma) = {reach:.1f} N): "
                      f"{what}", severity="warning")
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


#: the smallest f2 - f1 of the paper's study (section 4: f1 = 0.4 N, f2 = 0.7 N): the
#: participant model is calibrated there, and closer thresholds merge the two events
PAPER_MIN_GAP_N = 0.3


def design_issues(model: ProtocolModel, lines: Mapping[Loc, int]) -> list[Issue]:
    """The design tools' rules: blocks, counterbalancing, catch placement, repeated invalid
    presses, the 2IFC task and its reference, confidence ratings, breaks; each named
    condition exists and each combination makes sense."""
    from psychoclick.experiment.catch import rate_problem

    out: list[Issue] = []

    def issue(loc: Loc, message: str, value: Any = None, severity: str = "error") -> None:
        out.append(Issue(line=line_of(lines, loc), loc=loc, message=message, value=value,
                         severity=severity))

    names = set(model.conditions)
    catch_names = sorted(n for n, cm in model.conditions.items() if cm.catch)
    d, response = model.design, model.response

    def known(loc: Loc, name: str) -> bool:
        if name in names:
            return True
        near = difflib.get_close_matches(name, sorted(names), n=1)
        issue(loc, "names no condition" + (f"; did you mean {near[0]!r}?" if near else ""), name)
        return False

    # the catch rule
    rule_condition = None
    if d.catch is not None:
        loc = ("design", "catch")
        problem = rate_problem(d.catch.rate, d.catch.min_gap)
        if problem:
            issue(loc + ("rate",), problem.split(" (got")[0], d.catch.rate)
        if d.catch.condition is not None:
            if known(loc + ("condition",), d.catch.condition):
                rule_condition = d.catch.condition
                if not model.conditions[d.catch.condition].catch:
                    issue(loc + ("condition",), "must be a catch condition (catch: true)",
                          d.catch.condition)
        elif len(catch_names) == 1:
            rule_condition = catch_names[0]
        else:
            issue(loc, "needs 'condition': the protocol has "
                       + (f"{len(catch_names)} catch conditions ({', '.join(catch_names)})"
                          if catch_names else "no catch condition (catch: true)"))
        if d.adaptive is not None and d.adaptive.catch_every:
            issue(("design", "adaptive", "catch_every"), "and design.catch exclude each other",
                  d.adaptive.catch_every)
    if d.adaptive is not None and d.adaptive.catch_every and d.catch is None:
        issue(("design", "adaptive", "catch_every"),
              "places a catch trial every so many trials, which a participant learns; "
              "design.catch: {rate: ..., min_gap: ...} places them at random",
              d.adaptive.catch_every, "warning")

    # blocks and counterbalancing
    if d.adaptive is not None:
        for key in ("blocks", "counterbalance"):
            if getattr(d, key) is not None:
                issue(("design", key), "is for fixed designs: an adaptive design's "
                                       "procedures choose its trials")
    listed: set[str] = set()
    for b, conds in (d.blocks or {}).items():
        if not conds:
            issue(("design", "blocks", b), "must name at least one condition")
        for k, c in enumerate(conds):
            loc = ("design", "blocks", b, k)
            if not known(loc, c):
                continue
            if c in conds[:k]:
                issue(loc, "is named twice in the block", c)
            listed.add(c)
            if c == rule_condition:
                issue(loc, "is placed by design.catch; leave it out of the blocks", c)
            if c == _reference(model, catch_names):
                issue(loc, "is the 2IFC reference, presented in every trial's other interval", c)
    if d.blocks:
        rest = sorted(names - listed - {rule_condition, _reference(model, catch_names)})
        if rest:
            issue(("design", "blocks"), f"condition(s) {', '.join(rest)} are in no block: they "
                                        f"are never presented", severity="warning")
    if d.counterbalance and d.blocks is not None and len(d.blocks) < 2:
        issue(("design", "counterbalance"), "needs at least two blocks to order")

    # 2IFC
    if response.task == "2ifc":
        ref = response.reference
        loc = ("response", "reference")
        if ref is not None:
            known(loc, ref)
        elif len(catch_names) != 1:
            issue(("response",), "a 2ifc task needs 'reference': the protocol has "
                                 + (f"{len(catch_names)} catch conditions" if catch_names
                                    else "no catch condition (catch: true)")
                                 + " to present in the other interval")
        reference = _reference(model, catch_names)
        for k, p in enumerate(d.practice):
            if p == reference:
                issue(("design", "practice", k), "is the 2IFC reference: a trial of it against "
                                                 "itself has no right answer", p)
        if d.catch is not None:
            issue(("design", "catch"), "is for yes/no tasks: in a 2IFC task the reference "
                                       "interval is the blank")
        if d.adaptive is not None:
            if d.adaptive.catch_every:
                issue(("design", "adaptive", "catch_every"), "is for yes/no tasks: in a 2IFC "
                                                             "task the reference interval is "
                                                             "the blank")
            for name, cfg in d.adaptive.procedures.items():
                if isinstance(cfg, dict) and cfg.get("method") == "quest" \
                        and cfg.get("gamma") != 0.5:
                    issue(("design", "adaptive", "procedures", name, "gamma"),
                          "must be 0.5 in a 2IFC task (the guess rate of two intervals)",
                          cfg.get("gamma"))
        if not names - {reference}:
            issue(("conditions",), "a 2ifc task needs a condition besides its reference")

    # breaks
    b = model.breaks
    if b is not None and b.between_blocks and not (d.blocks or d.counterbalance):
        issue(("breaks", "between_blocks"), "the design has no blocks", severity="warning")
    return out


def _reference(model: ProtocolModel, catch_names: list[str]) -> str | None:
    if model.response.task != "2ifc":
        return None
    if model.response.reference is not None:
        return model.response.reference
    return catch_names[0] if len(catch_names) == 1 else None


#: the most grid points of a QUEST posterior (range / grain; PsychoPy's default is 500)
MAX_QUEST_GRID = 10_000


def _int(v: object) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _procedure_issues(model: ProtocolModel, issue) -> tuple[int, set[str]]:
    """Each adaptive procedure bounded: a trial cap (a staircase's ``max_trials``, a QUEST's
    ``n_trials``) of at most MAX_TRIALS_PER_PARTICIPANT, ``min_value`` and ``max_value``
    within the adapted parameter's bounds (a staircase without them walks below 0), a QUEST
    grid of at most MAX_QUEST_GRID points. Returns (trials of all procedures, names of the
    procedures with a problem: they are not parsed, so each problem is one line)."""
    ad = model.design.adaptive
    bound = PARAMETER_BOUNDS[ad.parameter]
    total, bad = 0, set()
    for name, cfg in ad.procedures.items():
        loc = ("design", "adaptive", "procedures", name)
        method = cfg.get("method")
        if method not in ("staircase", "quest"):
            continue  # the procedure's own parser names the methods
        cap_key = "max_trials" if method == "staircase" else "n_trials"
        cap = cfg.get(cap_key)
        if cap is None:
            bad.add(name)
            issue(loc, f"needs '{cap_key}' (at most {MAX_TRIALS_PER_PARTICIPANT}): without it a "
                       f"{method} may run without end")
        elif _int(cap) is not None:
            if cap > MAX_TRIALS_PER_PARTICIPANT:
                bad.add(name)
                issue(loc + (cap_key,), f"must be <= {MAX_TRIALS_PER_PARTICIPANT}", cap)
            else:  # an over-large cap is its own error, not also the total's
                total += max(cap, 0)
        log10 = cfg.get("scale") == "log10"
        for key in ("min_value", "max_value"):
            v = cfg.get(key)
            if v is None:
                bad.add(name)
                issue(loc, f"needs '{key}': the levels of {ad.parameter} must stay {bound.describe()}")
            elif isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) \
                    and not bound.contains(config_level(cfg, v)):
                bad.add(name)
                rule = f"must be {bound.describe()} for {ad.parameter}"
                if log10:
                    rule = f"10**{key} = {config_level(cfg, v):.4g} {rule} (scale: log10)"
                issue(loc + (key,), rule, v)
        grain, span = cfg.get("grain", 0.01), cfg.get("range")
        if method == "quest" and all(isinstance(x, int | float) and not isinstance(x, bool)
                                     for x in (grain, span)) and grain > 0 \
                and span / grain > MAX_QUEST_GRID:
            bad.add(name)
            issue(loc + ("range",), f"range / grain = {span / grain:.3g} grid points, more than "
                                    f"{MAX_QUEST_GRID}", span)
    if ad.catch_every and ad.catch_condition:
        total += total // (ad.catch_every - 1)  # a catch trial after every catch_every - 1
    return total, bad


def _block_sizes(model: ProtocolModel, n_conditions: int) -> list[int]:
    """The conditions each block presents (one block without named ones, a block per
    condition when counterbalanced), parametric levels counted, the conditions a catch rule
    places and a 2IFC reference not."""
    d = model.design
    par = d.parametric

    def size(name: str) -> int:
        return len(par.levels) if par is not None and name == par.condition else 1

    if d.blocks:
        return [sum(size(c) for c in conds) for conds in d.blocks.values()]
    catch = sorted(n for n, cm in model.conditions.items() if cm.catch)
    skipped = {_reference(model, catch)}
    if d.catch is not None:
        skipped.add(d.catch.condition or (catch[0] if len(catch) == 1 else None))
    n = n_conditions - sum(1 for c in skipped if c in model.conditions)
    return [1] * n if d.counterbalance else [n]


def size_issues(model: ProtocolModel, lines: Mapping[Loc, int], n_conditions: int
                ) -> tuple[list[Issue], set[str]]:
    """Bounded sizes (every size has a limit, so that what validates runs in bounded time
    and memory) and a ``max_run`` that some order keeps. ``n_conditions``: the runnable
    conditions, parametric levels counted. Returns (issues, adaptive procedures not to
    parse)."""
    out: list[Issue] = []

    def issue(loc: Loc, message: str, value: Any = None) -> None:
        out.append(Issue(line=line_of(lines, loc), loc=loc, message=message, value=value))

    d = model.design
    practice = len(d.practice)
    bad: set[str] = set()
    if d.adaptive is not None:
        main, bad = _procedure_issues(model, issue)
        per = practice + main
        what = f"{practice} practice + {main} adaptive trials"
    else:
        if not max_run_feasible(n_conditions, d.repetitions, d.max_run):
            issue(("design", "max_run"), f"cannot hold: one condition repeated {d.repetitions} "
                                         f"times runs {d.repetitions} in a row", d.max_run)
        sizes = _block_sizes(model, n_conditions)
        per = practice + sum(sizes) * d.repetitions
        what = (f"{sum(sizes)} conditions x {d.repetitions} repetitions + {practice} practice")
        if d.catch is not None and 0 < d.catch.rate < 1:
            from psychoclick.experiment.catch import max_catch, n_catch

            for k, size in enumerate(sizes):  # placed into each block (one, without blocks)
                n = size * d.repetitions
                if n_catch(n, d.catch.rate) > max_catch(n, d.catch.min_gap):
                    issue(("design", "catch"), f"{n_catch(n, d.catch.rate)} catch trials among "
                                               f"{n} other trials cannot each follow "
                                               f"{d.catch.min_gap} others"
                                               + (f" (block {k + 1})" if len(sizes) > 1 else ""))
                    break
                per += n_catch(n, d.catch.rate)
            what += " + catch trials"
    if per > MAX_TRIALS_PER_PARTICIPANT:
        issue(("design",), f"{what} = {per} trials per participant, more than "
                           f"{MAX_TRIALS_PER_PARTICIPANT}")
    p = model.participants
    n = p.count or len(p.ids or [])
    if n * per > MAX_STUDY_TRIALS and per <= MAX_TRIALS_PER_PARTICIPANT:
        issue(("participants",), f"{n} participants x {per} trials = {n * per} trials, more "
                                 f"than the {MAX_STUDY_TRIALS} a study may have")
    return out, bad
