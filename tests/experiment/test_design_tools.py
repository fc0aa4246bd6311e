"""The design tools of issue 25 as a protocol says them: blocks and their order,
counterbalancing, catch placement, invalid presses repeated, 2IFC, confidence, instructions
and breaks; what validate refuses; the resolved protocol keeps them."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from psychoclick.experiment.counterbalance import carryover_counts, williams_rows
from psychoclick.experiment.design import participant_plan
from psychoclick.experiment.protocol import load_protocol, validate_file
from psychoclick.experiment.sequence import fixed_queue, next_presentation
from psychoclick.experiment.study import participants, stimulus_interval, trial_draws

ROOT = Path(__file__).resolve().parents[2]

BASE = """name: tools
seed: 21
participants: {count: COUNT}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
  C3: {bending_on: f1, longitudinal_on: f1}
"""


def _protocol(tmp_path: Path, extra: str, count: int = 8) -> Path:
    f = tmp_path / "p.yaml"
    f.write_text(BASE.replace("COUNT", str(count)) + extra)
    return f


def _blocks_of(plan) -> list[str]:
    seen: list[str] = []
    for t in plan:
        if not t.is_practice and (not seen or seen[-1] != t.block_name):
            seen.append(t.block_name)
    return seen


def test_blocks_counterbalanced_by_a_williams_design(tmp_path):
    f = _protocol(tmp_path, """design:
  repetitions: 2
  practice: [C1]
  blocks: {A: [C1, C0], B: [C2, C0], C: [C3, C0], D: [C1, C2]}
  counterbalance: latin-square
""")
    study = load_protocol(f).study()
    orders, rows = [], []
    for i in range(8):
        plan = participant_plan(study.design, study.seed, i)
        assert plan[0].is_practice and plan[0].block == -1
        blocks = _blocks_of(plan)
        assert sorted(blocks) == ["A", "B", "C", "D"]  # every block once
        for t in plan[1:]:
            assert t.block == blocks.index(t.block_name)  # block: its place in the run
        counts = Counter((t.block_name, t.condition) for t in plan if not t.is_practice)
        assert set(counts.values()) == {2}  # each condition of a block, repetitions times
        orders.append(blocks)
        rows.append(plan[1].counterbalance_row)
    # 8 participants = two complete squares of 4: each block once in each position per
    # square, each ordered pair of blocks adjacent once per square
    for square in (orders[:4], orders[4:]):
        for position in range(4):
            assert sorted(o[position] for o in square) == ["A", "B", "C", "D"]
        index = {b: k for k, b in enumerate("ABCD")}
        design = [[index[b] for b in o] for o in square]
        assert set(carryover_counts(design, 4).values()) == {1}
    assert sorted(rows[:4]) == sorted(rows[4:]) == [0, 1, 2, 3]


def test_conditions_counterbalanced_as_blocks_of_their_own(tmp_path):
    f = _protocol(tmp_path, "design: {repetitions: 3, counterbalance: latin-square}\n", count=6)
    study = load_protocol(f).study()
    assert len(williams_rows(4)) == 4
    for i in range(4):
        plan = participant_plan(study.design, study.seed, i)
        blocks = _blocks_of(plan)
        assert sorted(blocks) == ["C0", "C1", "C2", "C3"]
        assert all(t.condition == t.block_name for t in plan)  # a block is its condition


def test_a_random_or_fixed_block_order(tmp_path):
    blocks = "  blocks: {A: [C1, C0], B: [C2, C0], C: [C3, C0]}\n"
    fixed = load_protocol(_protocol(tmp_path, "design:\n  repetitions: 1\n" + blocks
                                    + "  block_order: fixed\n")).study()
    assert all(_blocks_of(participant_plan(fixed.design, fixed.seed, i)) == ["A", "B", "C"]
               for i in range(5))
    rnd = load_protocol(_protocol(tmp_path, "design:\n  repetitions: 1\n" + blocks)).study()
    orders = {tuple(_blocks_of(participant_plan(rnd.design, rnd.seed, i))) for i in range(8)}
    assert len(orders) > 2  # drawn per participant (node (4, i))
    assert orders == {tuple(_blocks_of(participant_plan(rnd.design, rnd.seed, i)))
                      for i in range(8)}


def test_a_design_without_the_new_tools_plans_as_before():
    """The paper's study: the same plan from node (1, i) as before blocks existed."""
    import numpy as np

    from psychoclick.experiment.design import plan

    study = load_protocol(ROOT / "protocols" / "paper.yaml").study()
    for i in range(3):
        rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(1, i)))
        assert participant_plan(study.design, study.seed, i) == plan(study.design, rng)


def test_an_invalid_press_is_presented_again_later_in_its_block(tmp_path):
    f = _protocol(tmp_path, """design:
  repetitions: 2
  blocks: {A: [C1, C2], B: [C3, C0]}
  block_order: fixed
  repeat_invalid: {max_repeats: 2}
""")
    study = load_protocol(f).study()
    person = participants(study, ["P01"])[0]
    plan = participant_plan(study.design, study.seed, 0)

    def row(t, condition, valid=True):
        return {"trial_index": str(t), "condition": condition, "valid": str(valid)}

    # the first trial invalid: it comes back within block A (4 trials), after 1 to 3 others
    done = [row(0, plan[0].condition, valid=False)]
    queue = fixed_queue(study, 0, done)
    assert len(queue) == len(plan)  # one more trial to present
    block_a = [t for t in queue if t.block_name == "A"]
    assert len(block_a) == 4 and queue[:4] == block_a
    (again,) = [t for t in block_a if t.repeat_of == 0]
    assert again.condition == plan[0].condition and queue.index(again) >= 1
    # invalid each time: presented again at most twice, then the next planned trial
    done = []
    for _ in range(6):
        nxt = next_presentation(study, person, done)
        cond = nxt.draw.planned.condition
        valid = not (cond == plan[0].condition and nxt.draw.planned.block_name == "A"
                     and sum(r["condition"] == cond for r in done) < 3)
        done.append(row(nxt.trial_index, cond, valid))
    repeats = [r for r in done if r["valid"] == "False"]
    assert len(repeats) == 3  # the first presentation and its two repeats
    # a record that does not follow the plan is refused, not run
    with pytest.raises(Exception, match="does not follow its plan"):
        fixed_queue(study, 0, [row(0, "C0")] if plan[0].condition != "C0" else [row(0, "C1")])


def test_2ifc_draws_each_interval_from_its_own_node(tmp_path):
    f = _protocol(tmp_path, "response: 2ifc\ndesign: {repetitions: 10}\n", count=2)
    resolved = load_protocol(f)
    study = resolved.study()
    assert study.two_interval and study.reference_condition == "C0"
    assert "C0" not in study.design.conditions  # the reference is every other interval
    person = participants(study, ["P01"])[0]
    draws = trial_draws(study, person)
    assert len(draws) == 30 and {d.planned.condition for d in draws} == {"C1", "C2", "C3"}
    first = Counter(d.stimulus_interval for d in draws)
    assert set(first) == {1, 2} and min(first.values()) >= 8
    for d in draws:
        assert d.stimulus_interval == stimulus_interval(study, 0, d.planned.trial_index)
        assert d.reference.spec.condition.name == "C0"
        assert d.device_seed != d.reference.device_seed
        order = d.intervals
        assert order[d.stimulus_interval - 1].spec is d.spec
    # one at a time (a resume's node by node) gives the same numbers as the whole plan
    again = next_presentation(study, person, [])
    assert again.draw == draws[0]
    assert "reference: C0" in resolved.to_yaml(seed=study.seed)


@pytest.mark.parametrize(("extra", "message"), [
    ("response: 2ifc\nconditions: {}\n", None),
    ("response: {task: 2ifc, reference: C9}\n", "names no condition"),
    ("response: {reference: C1}\n", "'reference' is the other interval of a 2ifc task"),
    ("response: 2ifc\ndesign: {practice: [C0]}\n", "is the 2IFC reference"),
    ("response: 2ifc\ndesign: {catch: {rate: 0.2}}\n", "is for yes/no tasks"),
    ("response: {confidence: '1-1'}\n", "LOW-HIGH"),
    ("design: {blocks: {A: [C1], B: [C7]}}\n", "names no condition"),
    ("design: {blocks: {A: [C1, C0]}, catch: {rate: 0.2}}\n", "is placed by design.catch"),
    ("design: {counterbalance: latin-square, block_order: fixed}\n", "exclude each other"),
    ("design: {catch: {rate: 0.5, min_gap: 1}}\n", "below 1 / (min_gap + 1)"),
    ("design: {catch: {rate: 0.2, condition: C1}}\n", "must be a catch condition"),
    ("design: {repetitions: 5, catch: {rate: 0.24, min_gap: 3}, blocks: {A: [C1]}}\n",
     "cannot each follow"),
    ("design: {repeat_invalid: {max_repeats: 0}}\n", "greater than or equal to 1"),
    ("design: {invalid_if: [no_f3]}\n", "no_f1"),
    ("breaks: {text: hi}\n", "give 'every' or 'between_blocks: true'"),
])
def test_what_validate_refuses(tmp_path, extra, message):
    if message is None:
        return  # (the first case only checks the table builds)
    f = _protocol(tmp_path, extra)
    resolved, errors, _ = validate_file(f)
    assert resolved is None and any(message in e for e in errors), errors
    assert all(e.startswith(f"{f}:") for e in errors)


def test_what_validate_warns_about(tmp_path):
    _, errors, warnings = validate_file(_protocol(tmp_path, "stimulus: {f2_n: 0.55}\n"))
    assert not errors
    assert any("smallest gap the paper used (0.3 N" in w and "conditions.C1.f2_n" in w
               for w in warnings), warnings
    _, _, warnings = validate_file(_protocol(tmp_path, "breaks: {between_blocks: true}\n"))
    assert any("breaks.between_blocks: the design has no blocks" in w for w in warnings)
    _, _, warnings = validate_file(_protocol(tmp_path, "design: {blocks: {A: [C1, C0]}}\n"))
    assert any("C2, C3 are in no block" in w for w in warnings)


def test_the_resolved_protocol_keeps_every_new_field(tmp_path):
    f = _protocol(tmp_path, """response: {task: 2ifc, confidence: 1-4}
instructions: {practice: Practice now., main: The experiment., end: Thanks.}
breaks: {every: 10, between_blocks: true, text: Rest.}
design:
  repetitions: 2
  practice: [C1]
  blocks: {A: [C1, C2], B: [C3]}
  counterbalance: latin-square
  repeat_invalid: true
  invalid_if: [no_f1, no_f2]
""")
    first = load_protocol(f)
    again = tmp_path / "resolved.yaml"
    again.write_text(first.to_yaml(seed=first.model.seed))
    second = load_protocol(again)
    assert second.design == first.design and second.study() == first.study()
    assert second.model.instructions == first.model.instructions
    assert second.model.breaks == first.model.breaks
    assert second.model.response.reference == "C0"  # the default, written out
    assert first.design.max_repeats == 2 and first.design.invalid_if == ("no_f1", "no_f2")
    assert first.study().confidence == (1, 4)


def test_f2_given_as_f1_plus_a_gap_moves_with_f1(tmp_path):
    f = _protocol(tmp_path, "stimulus: {f1_n: 0.5, f2_minus_f1_n: 0.3}\n"
                  .replace("}", "}\n").rstrip() + "\n")
    text = f.read_text().replace("  C2: {bending_on: f2}", "  C2: {bending_on: f2, f1_n: 0.6}")
    text = text.replace("  C3: {bending_on: f1, longitudinal_on: f1}",
                        "  C3: {bending_on: f1, longitudinal_on: f1, f2_n: 0.9}")
    f.write_text(text)
    resolved = load_protocol(f)
    assert resolved.conditions["C1"].f2_n == pytest.approx(0.8)  # 0.5 + 0.3
    assert resolved.conditions["C2"].f2_n == pytest.approx(0.9)  # its own f1 + the gap
    assert resolved.conditions["C3"].f2_n == pytest.approx(0.9)  # its own f2
    again = tmp_path / "resolved.yaml"
    again.write_text(resolved.to_yaml(seed=1))
    assert dict(load_protocol(again).conditions) == dict(resolved.conditions)
    _, errors, _ = validate_file(_protocol(tmp_path, "stimulus: {f2_n: 0.7, f2_minus_f1_n: 0.3}\n"))
    assert any("give 'f2_n' or 'f2_minus_f1_n'" in e for e in errors)
