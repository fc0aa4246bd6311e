"""Bounded, finite, validated protocols (issue 13): NaN and infinities refused in every
numeric field, every size bounded, the README's table of bounds the schema's, and what
validates being what runs."""

from __future__ import annotations

import copy
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from psychoclick import yaml_lines
from psychoclick.experiment import schema
from psychoclick.experiment.checks import MAX_QUEST_GRID
from psychoclick.experiment.protocol import validate_file
from psychoclick.participant.population import PAPER_POPULATION_FILE, PRESS_BOUNDS

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "protocols").glob("*.yaml"))


def _numeric_leaves(tree, loc=()):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _numeric_leaves(v, loc + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _numeric_leaves(v, loc + (i,))
    elif isinstance(tree, int | float) and not isinstance(tree, bool):
        yield loc


def _set(tree, loc, value):
    for p in loc[:-1]:
        tree = tree[p]
    tree[loc[-1]] = value


def _with_inline_population_and_press(tree):
    tree = copy.deepcopy(tree)
    pop = yaml.safe_load(PAPER_POPULATION_FILE.read_text())
    tree["press"] = pop.pop("press")
    tree["participants"]["population"] = pop
    return tree


@pytest.mark.parametrize("inline", [False, True], ids=["as-shipped", "inline-population-and-press"])
@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_nan_and_infinities_are_refused_in_every_numeric_field(tmp_path, path, inline):
    base = yaml.safe_load(path.read_text())
    if inline:
        base = _with_inline_population_and_press(base)
    leaves = list(_numeric_leaves(base))
    assert len(leaves) >= 10
    f = tmp_path / "p.yaml"
    for loc in leaves:
        for bad in (float("nan"), float("inf"), float("-inf")):
            tree = copy.deepcopy(base)
            _set(tree, loc, bad)
            f.write_text(yaml.safe_dump(tree, sort_keys=False))
            resolved, errors, _ = validate_file(f)
            key = next(str(p) for p in reversed(loc) if isinstance(p, str))
            assert resolved is None and len(errors) == 1, (loc, bad, errors)
            assert re.match(re.escape(str(f)) + r":\d+: ", errors[0]) and key in errors[0], errors


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_the_shipped_protocols_stay_valid_without_warnings(path):
    resolved, errors, warnings = validate_file(path)
    assert resolved is not None and errors == [] and warnings == []


def test_validate_imports_no_numpy_scipy_or_numba():
    code = ("import sys; from psychoclick.cli.main import main; main(['validate', sys.argv[1]]);"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'scipy', 'numba'}))")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "protocols" / "paper.yaml")],
                         capture_output=True, text=True, check=True, cwd=ROOT).stdout
    assert out.strip().splitlines()[-1] == "[]"


def _paper(tmp_path, old: str, new: str) -> Path:
    text = (ROOT / "protocols" / "paper.yaml").read_text()
    assert old in text
    f = tmp_path / "p.yaml"
    f.write_text(text.replace(old, new, 1))
    return f


def test_a_study_at_the_trial_bound_validates_and_one_above_does_not(tmp_path):
    # 3 conditions x 33 repetitions + 3 practice = 102 trials per participant
    assert 980 * 102 <= schema.MAX_STUDY_TRIALS < 981 * 102
    f = _paper(tmp_path, "count: 10\n", "count: 980\n")
    f.write_text(f.read_text().replace("repetitions: 10", "repetitions: 33"))
    assert validate_file(f)[1] == []
    f.write_text(f.read_text().replace("count: 980", "count: 981"))
    (error,) = validate_file(f)[1]
    assert "981 participants x 102 trials = 100062 trials, more than the 100000" in error


def test_f1_above_any_plausible_press_warns(tmp_path):
    # the paper's press model: 1.5 N x exp(3 hypot(0.25, 0.20)) = 3.92 N
    f = _paper(tmp_path, "f1_n: 0.4 ", "f1_n: 3.8 ")
    f.write_text(f.read_text().replace("f2_n: 0.7 ", "f2_n: 3.85"))
    resolved, errors, warnings = validate_file(f)
    assert errors == [] and not any("above any plausible press" in w for w in warnings)
    f.write_text(f.read_text().replace("f1_n: 3.8 ", "f1_n: 50 ").replace("f2_n: 3.85", "f2_n: 50.3"))
    resolved, errors, warnings = validate_file(f)
    assert errors == []
    line = next(i for i, t in enumerate(f.read_text().splitlines(), 1)
                if t.lstrip().startswith("f1_n:"))
    assert any(f":{line}: warning: stimulus.f1_n: f1 = 50 N is above any plausible press" in w
               and "= 3.9 N): every trial would be flagged no_f1" in w for w in warnings), warnings


def test_an_adaptive_procedure_is_checked_at_both_of_its_extremes(tmp_path):
    text = (ROOT / "protocols" / "ub_staircase.yaml").read_text()
    text = text.replace("parameter: u_b_m_s", "parameter: f1_n").replace(
        "        min_value: 0.005\n        max_value: 0.5\n        n_reversals",
        "        min_value: 0.1\n        max_value: 0.5\n        n_reversals")
    f = tmp_path / "p.yaml"
    f.write_text(text)
    resolved, errors, _ = validate_file(f)
    # at f1 = 0.1 N the shared release_n = 0.2 N is above f1: a run would fail there
    assert resolved is None and len(errors) >= 1
    line = 1 + text[:text.index("        min_value: 0.1")].count("\n")
    assert any(f":{line}: design.adaptive.procedures.staircase.min_value: 'release_n' must be "
               f"in [0, f1_n) (got f1_n=0.1, release_n=0.2)" in e for e in errors), errors


def test_a_max_run_that_holds_validates_under_every_order(tmp_path):
    for order in ("random", "fullRandom", "sequential"):
        f = _paper(tmp_path, "order: random ", f"order: {order}\n  max_run: 1 ")
        resolved, errors, _ = validate_file(f)
        assert errors == [], errors
        assert resolved.design.max_run == 1


def test_the_press_bounds_are_the_population_files():
    for name, (lo, hi) in PRESS_BOUNDS.items():
        meta = {type(m).__name__: m for m in schema.PressModelModel.model_fields[name].metadata}
        assert (meta["Ge"].ge, meta["Le"].le) == (lo, hi), name


def _readme_protocols_section() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index("## Protocols")
    return re.sub(r"(?<=\d),(?=\d{3})", "", text[start:text.index("\n## ", start + 1)])


@pytest.mark.parametrize("value", [
    schema.MAX_PARTICIPANTS, schema.MAX_CONDITIONS, schema.MAX_LEVELS, schema.MAX_REPETITIONS,
    schema.MAX_PRACTICE, schema.MAX_PROCEDURES, schema.MAX_TRIALS_PER_PARTICIPANT,
    schema.MAX_STUDY_TRIALS, schema.MAX_DESCRIPTION_CHARS, yaml_lines.MAX_DEPTH,
    yaml_lines.MAX_NODES, MAX_QUEST_GRID, "1 MiB", "2^64", "[A-Za-z0-9][A-Za-z0-9_-]{0,31}",
    "1000 V", "0.2 ms", "100 N", "10 m/s",
])
def test_the_readme_lists_every_bound(value):
    assert str(value) in _readme_protocols_section()
