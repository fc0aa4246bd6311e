"""Generated protocols (issue 13): mutations of the shipped ones, with random values of
random types in random fields, added and deleted keys. Each either fails ``validate_file``
with only ``FILE:LINE:`` lines, or resolves, and then its study plans every trial of its
first participant (``trial_draws``) without an exception: what validates, runs."""

from __future__ import annotations

import itertools
import math
import re
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support import FUZZ

from psychoclick.experiment.protocol import validate_file
from psychoclick.experiment.schema import ProtocolModel
from psychoclick.experiment.study import participants, trial_draws

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = {p.stem: yaml.safe_load(p.read_text()) for p in sorted((ROOT / "protocols").glob("*.yaml"))}

#: words a protocol uses, so that mutations often hit something meaningful
WORDS = ["", "paper", "C0", "C1", "C2", "C3", "f1", "f2", "never", "random", "fullRandom",
         "sequential", "staircase", "quest", "lin", "log", "u_b_m_s", "u_m_s", "f1_n",
         "drive_frequency_hz", "f2_minus_f1_n", "averaged", "carrier", "../../x", "/abs/P01",
         "a.b", "P01", "x" * 300, "nowhere.yaml", "/dev/null", "normal", "weibull"]
KEYS = sorted({k for m in (ProtocolModel, *[f.annotation for f in ProtocolModel.model_fields.values()
                                            if isinstance(f.annotation, type)])
               for k in getattr(m, "model_fields", {})}
              | {"repetitions", "order", "max_run", "practice", "parametric", "adaptive", "levels",
                 "condition", "parameter", "procedures", "min_value", "max_value", "max_trials",
                 "n_trials", "catch_every", "catch_condition", "count", "ids", "population",
                 "f1_n", "f2_n", "u_b_m_s", "bending_on", "catch", "voltage_limit_v",
                 "response_time_s", "threshold_log_sd", "false_alarm_mean"})

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-2.0, 2.0),
    st.floats(0.0, 1e5),
    st.integers(-3, 12),
    st.integers(-(2**70), 2**70),
    st.booleans(),
    st.none(),
    st.sampled_from(WORDS),
    st.text(max_size=20),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=6),
    st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=6), scalars, max_size=4),
)


def _like(leaf) -> st.SearchStrategy:
    if isinstance(leaf, bool):
        return st.booleans()
    if isinstance(leaf, int):
        return st.one_of(st.integers(-2, 3 * min(abs(leaf), 2**64) + 3), st.integers(-(2**64), 2**64))
    if isinstance(leaf, float):
        top = 3 * abs(leaf) + 1 if math.isfinite(leaf) and abs(leaf) < 1e300 else 1e6
        return st.one_of(st.floats(-1.0, top), st.floats(allow_nan=True, allow_infinity=True))
    return st.sampled_from(WORDS) | st.text(max_size=8)


def _nodes(tree, loc=()):
    """(loc, node) of every mapping and list in the tree, and of every leaf."""
    yield loc, tree
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _nodes(v, loc + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _nodes(v, loc + (i,))


def _at(tree, loc):
    for p in loc:
        tree = tree[p]
    return tree


ALL_OPS = ("tweak", "tweak", "tweak", "set", "set", "delete", "add")


@st.composite
def protocols(draw, ops=ALL_OPS):
    """A shipped protocol after 1 to 4 mutations: ``tweak`` a leaf to another value of its
    type, ``set`` any node to any value, ``delete`` a key or item, ``add`` a key or item."""
    tree = yaml.safe_load(yaml.safe_dump(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))]))
    for _ in range(draw(st.integers(1, 4))):
        nodes = list(_nodes(tree))
        loc, node = draw(st.sampled_from(nodes))
        op = draw(st.sampled_from(ops))
        if op == "tweak" and loc and not isinstance(node, dict | list):
            # the same type, another value: keeps the structure, so that more protocols
            # resolve and reach the planner
            _at(tree, loc[:-1])[loc[-1]] = draw(_like(node))
        elif op == "add" and isinstance(node, dict):
            node[draw(st.sampled_from(KEYS))] = draw(values)
        elif op == "add" and isinstance(node, list):
            node.append(draw(values))
        elif loc and op == "delete":
            parent = _at(tree, loc[:-1])
            del parent[loc[-1]]
        elif loc:
            _at(tree, loc[:-1])[loc[-1]] = draw(values)
    return tree


def _expected_trials(resolved) -> int:
    d = resolved.design
    from psychoclick.experiment.catch import n_catch

    blocks = d.block_list()
    n_other = [len(conds) * d.repetitions for _, conds in blocks]
    return len(d.practice) + sum(n + (n_catch(n, d.catch.rate) if d.catch else 0)
                                 for n in n_other)


def check(tree) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "p.yaml"
        f.write_text(yaml.safe_dump(tree, allow_unicode=True))
        resolved, errors, warnings = validate_file(f)
        shape = re.compile(re.escape(str(f)) + r":\d+: \S")
        for line in errors + warnings:
            assert shape.match(line) and "\n" not in line and "Traceback" not in line, line
        if resolved is None:
            assert errors
            FUZZ.tried("generated protocol", "one-line error")
            return
        FUZZ.tried("generated protocol (resolved, planned)")
        study = resolved.study()
        people = participants(study, study.participant_ids[:1])
        draws = trial_draws(study, people[0])
        assert len(draws) == _expected_trials(resolved)
        for d in draws:
            assert d.planned.condition in study.conditions
            assert all(math.isfinite(x) for x in (d.press.peak_force_n, d.press.press_rate_n_s,
                                                   d.press.hold_s, d.press.release_rate_n_s))
        m = resolved.model.design.max_run
        if m is not None and resolved.adaptive is None:
            main = [d.planned.condition for d in draws if not d.planned.is_practice]
            assert max(len(list(g)) for _, g in itertools.groupby(main)) <= m


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=protocols())
def test_a_generated_protocol_fails_with_file_lines_or_plans_every_trial(tree):
    check(tree)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=protocols(ops=("tweak",)))
def test_a_protocol_with_other_values_fails_with_file_lines_or_plans_every_trial(tree):
    check(tree)
