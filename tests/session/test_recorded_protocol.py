"""psychoclick.record.protocol: the one reader of a session's protocol.yaml facts (the report,
verify and the exports read them through it)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from psychoclick.errors import ProtocolError
from psychoclick.experiment.protocol import load_protocol
from psychoclick.record.protocol import design_fingerprint, parse_protocol
from psychoclick.simulate.predictions import fingerprint

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "protocols").glob("*.yaml"))


@pytest.mark.parametrize("source", SHIPPED, ids=lambda p: p.stem)
def test_a_resolved_protocol_says_what_psychoclick_ran(source: Path) -> None:
    resolved = load_protocol(source)
    text = resolved.to_yaml(seed=resolved.model.seed)
    recorded = parse_protocol(text.encode("utf-8"), where="protocol.yaml")
    assert recorded.name == resolved.name and recorded.seed == resolved.model.seed
    assert recorded.participant_ids == resolved.participant_ids
    assert recorded.conditions == tuple(resolved.model.conditions)
    assert recorded.catch == {n: c.catch for n, c in resolved.model.conditions.items()}
    if resolved.reference:
        assert recorded.reference is not None
        assert recorded.reference.table == resolved.reference
    else:
        assert recorded.reference is None
    # the same procedures, fresh, as the runner's (Staircase, Quest and Log10Levels compare
    # by settings and history)
    assert recorded.adaptive == resolved.adaptive
    # the fingerprint a prediction of it carries, and that of PyYAML's reading of the text
    assert recorded.fingerprint == fingerprint(resolved) == design_fingerprint(yaml.safe_load(text))


def test_a_protocol_yaml_beside_other_data_may_say_little() -> None:
    bare = parse_protocol(b"conditions:\n  S: {catch: false}\n  N: {}\n", where="p.yaml")
    assert bare.conditions == ("S", "N") and bare.catch == {"S": False}
    assert (bare.name, bare.seed, bare.participant_ids, bare.reference, bare.adaptive) == (
        None, None, None, None, None)
    listed = parse_protocol(b"conditions:\n- {name: A, catch: true}\n- {name: B}\n", where="p")
    assert listed.conditions == ("A", "B") and listed.catch == {"A": True}
    empty = parse_protocol(b"# nothing\n", where="p.yaml")
    assert empty.document == {} and empty.conditions == ()


def test_seed_and_participants_are_read_as_written() -> None:
    counted = parse_protocol(b"seed: 7\nparticipants: {count: 3}\n", where="p")
    assert counted.seed == 7 and counted.participant_ids == ("P01", "P02", "P03")
    listed = parse_protocol(b"participants: {ids: [A, 7], count: 3}\n", where="p")
    assert listed.participant_ids == ("A", "7")
    odd = parse_protocol(b"seed: abc\nparticipants: {count: many}\n", where="p")
    assert odd.seed == "abc" and odd.participant_ids is None


def test_numbers_follow_psychoclicks_yaml_rules() -> None:
    # 1e1 is a number (YAML 1.1 would read text), as for every file psychoclick reads
    recorded = parse_protocol(b"reference:\n  table:\n    C1: {median_pct: 1e1}\n", where="p")
    assert recorded.reference.table == {"C1": {"median_pct": 10.0}}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("conditions:\n  C0: {catch: 'yes'}\n",
         "p.yaml:2: 'conditions.C0.catch' must be true or false (got 'yes')"),
        ("conditions: 3\n", "p.yaml:1: 'conditions' must be a mapping of NAME: {...} (got int)"),
        ("conditions:\n- {catch: true}\n", "p.yaml:2: 'conditions[0]' needs a 'name' field"),
        ("reference:\n  table:\n    C1: {median: 30}\n",
         "p.yaml:3: 'reference.table.C1.median' is not a Table 1 statistic (allowed: "),
        ("reference:\n  table:\n    C1:\n      std_pct: '8'\n",
         "p.yaml:4: 'reference.table.C1.std_pct' must be a number (got '8')"),
        ("reference: [1]\n", "p.yaml:1: 'reference' must be a mapping with a 'table' mapping"),
        ("design:\n  adaptive: {procedures: {}}\n",
         "p.yaml:2: 'design.adaptive.condition' must be a string (got None)"),
        ("design:\n  adaptive:\n    condition: C1\n    parameter: u_b_m_s\n    interleave: shuffled\n"
         "    procedures: {}\n",
         "p.yaml:5: 'design.adaptive.interleave' must be random or sequential (got 'shuffled')"),
        ("design:\n  adaptive:\n    condition: C1\n    parameter: u_b_m_s\n    procedures:\n"
         "      s1: {method: staircase, start: 0.3, step_sizes: [0.1], step_type: lin, n_up: 0}\n",
         "p.yaml:6: 'design.adaptive.procedures.s1': 'n_up' must be at least 1 (got n_up=0)"),
        ("design:\n  adaptive:\n    condition: C1\n    parameter: u_b_m_s\n    procedures:\n"
         "      q: {method: quest, start_guess: 0, start_sd: 1, gamma: 0.1, n_trials: 5,\n"
         "          condition: [C2]}\n",
         "p.yaml:7: 'design.adaptive.procedures.q.condition' must be a string (got ['C2'])"),
        ("- 1\n", "p.yaml: must be a mapping (got list)"),
        ("name: a\nname: b\n", "p.yaml:2: name: duplicate key 'name' (first at line 1, again "
                               "at line 2)"),
        ("seed: 017\nname: a\nname: b\n", "p.yaml:1: seed: an ambiguous number '017'"),
        (f"conditions:\n  C0: {{catch: '{'x' * 5000}'}}\n",
         "p.yaml:2: 'conditions.C0.catch' must be true or false (got 'xxxxx"),
    ],
)
def test_every_refusal_is_one_line_naming_file_line_field_and_value(text: str, message: str):
    with pytest.raises(ProtocolError) as error:
        parse_protocol(text.encode("utf-8"), where="p.yaml")
    line = str(error.value)
    assert line.startswith(message), line
    assert "\n" not in line and len(line) < 400


def test_several_yaml_problems_are_the_first_and_a_count():
    with pytest.raises(ProtocolError) as error:
        parse_protocol(b"a: 1\na: 2\nb: 017\n", where="p.yaml")
    assert str(error.value).endswith("(and 1 more)") and "\n" not in str(error.value)


def test_a_file_that_is_not_text_is_refused_with_its_line():
    with pytest.raises(ProtocolError, match=r"^p.yaml:2: not UTF-8 text"):
        parse_protocol(b"name: a\nseed: \xff\n", where="p.yaml")


TINY = """name: tiny
seed: 4
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design: {repetitions: 1, order: sequential}
"""


def test_verify_reads_the_seed_and_participants_through_it(tmp_path: Path) -> None:
    import hashlib
    import json

    from psychoclick.session.runner import run_session
    from psychoclick.session.verify import verify

    (tmp_path / "tiny.yaml").write_text(TINY)
    session = run_session(tmp_path / "tiny.yaml", out=tmp_path / "s", progress=False).path
    assert verify(session).ok

    def rewrite(old: str, new: str) -> None:
        # protocol.yaml changed and session.json's sha256 with it: only its facts can tell
        text = (session / "protocol.yaml").read_text().replace(old, new, 1)
        (session / "protocol.yaml").write_text(text)
        meta = json.loads((session / "session.json").read_text())
        meta["protocol_sha256"] = hashlib.sha256(text.encode()).hexdigest()
        (session / "session.json").write_text(json.dumps(meta))

    rewrite("seed: 4", "seed: 5")
    assert verify(session).damage == (
        "session.json: seed 4, but protocol.yaml (the record the session ran) says 5",)
    rewrite("seed: 5", "seed: 4")
    rewrite("count: 2", "count: 1")
    assert verify(session).damage == ("session.json: participant(s) ['P02'] are not in "
                                      "protocol.yaml",)
    rewrite("count: 1", "count: 2")
    assert verify(session).ok
    rewrite("catch: true", "catch: maybe")
    (problem,) = verify(session).damage
    assert problem.startswith("protocol.yaml:") and problem.endswith(
        ": 'conditions.C0.catch' must be true or false (got 'maybe')")
