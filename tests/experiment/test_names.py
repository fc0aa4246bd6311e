"""One identifier rule for participant ids, condition names, procedure names and the
protocol name (psychoclick/names.py, issue 13)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from psychoclick.experiment.protocol import load_protocol, validate_file
from psychoclick.names import IDENTIFIER_PATTERN, check_identifier, identifier_problem

ROOT = Path(__file__).resolve().parents[2]
GOOD = ["P01", "C1", "a", "0", "C1_60deg", "ub-threshold", "x" * 32, "Z9_-"]
BAD = ["", "/abs/P01", "../../ESCAPED", "P.01", "a.b", "x" * 33, "-C0", "_C0", "C 1", "C@1",
       "C/1", "é", "P01\n", "\tP01", "C1:", "٣"]


@pytest.mark.parametrize("name", GOOD)
def test_good_names(name):
    assert identifier_problem("a participant id", name) is None
    assert check_identifier("a participant id", name) == name


@pytest.mark.parametrize("name", BAD)
def test_bad_names_name_the_rule_and_the_value(name):
    with pytest.raises(ValueError) as exc:
        check_identifier("a participant id", name)
    assert str(exc.value).startswith("a participant id must be 1 to 32 letters, digits")
    assert f"(got {name!r})" in str(exc.value)


def test_non_text_is_refused():
    assert "must be text" in identifier_problem("a condition name", 3)


def test_the_module_imports_nothing_but_re():
    tree = ast.parse((ROOT / "psychoclick" / "names.py").read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert imported == {"re", "__future__"}
    assert IDENTIFIER_PATTERN == r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}"


PROTOCOL = """name: {name}
participants: {{ids: [{pid}]}}
conditions:
  {cond}: {{catch: true}}
"""


@pytest.mark.parametrize("name", ["a.b", "../x", "x" * 33, "-a"])
def test_the_protocol_applies_the_same_rule_to_every_kind_of_name(tmp_path, name):
    q = repr(name)
    for kind, text in (("the protocol name", PROTOCOL.format(name=q, pid="P01", cond="C0")),
                       ("a participant id", PROTOCOL.format(name="ok", pid=q, cond="C0")),
                       ("a condition name", PROTOCOL.format(name="ok", pid="P01", cond=q))):
        f = tmp_path / "p.yaml"
        f.write_text(text)
        _, errors, _ = validate_file(f)
        assert len(errors) == 1 and f"{kind} must be 1 to 32 letters" in errors[0], errors


def test_generated_level_names_are_allowed():
    resolved = load_protocol(ROOT / "protocols" / "ub_threshold.yaml")
    assert "C1@0.05" in resolved.conditions
