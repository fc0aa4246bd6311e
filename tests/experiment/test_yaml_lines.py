"""The bounded YAML reader every file goes through (issue 13): merge keys, duplicate keys,
numbers with exponents, the limits on size, depth and alias expansion."""

from __future__ import annotations

from pathlib import Path

import pytest

from psychoclick.errors import ProtocolError
from psychoclick.experiment.protocol import validate_file
from psychoclick.yaml_lines import (
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_NODES,
    load_yaml_with_lines,
)

ROOT = Path(__file__).resolve().parents[2]


def _load(tmp_path: Path, text: str | bytes):
    f = tmp_path / "f.yaml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    return load_yaml_with_lines(f)


MERGED = """name: merged
participants: {count: 5}
conditions:
  C0: {catch: true}
  C1: &click
    bending_on: f1
    longitudinal_on: f1
    invert_bending_at: f2
  C1_firm: {<<: *click, f1_n: 0.5}
  C1_first: {f1_n: 0.5, <<: *click}
"""


def test_merge_keys_work_and_explicit_keys_win(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text(MERGED)
    resolved, errors, _ = validate_file(f)
    assert errors == []
    c1, firm, first = (resolved.conditions[n] for n in ("C1", "C1_firm", "C1_first"))
    assert firm.condition.invert_bending_at == "f2" and firm.f1_n == 0.5 and c1.f1_n == 0.4
    assert first.f1_n == 0.5 and first.condition.bending_on == "f1"
    data, lines = load_yaml_with_lines(f)
    # a merged value's line is where it is written: in the anchored mapping
    assert lines[("conditions", "C1_firm", "bending_on")] == 6
    assert lines[("conditions", "C1_firm", "f1_n")] == 9
    assert lines[("conditions", "C1_firm")] == 9


def test_the_first_of_several_merged_mappings_wins(tmp_path):
    data, _ = _load(tmp_path, "a: &a {x: 1, y: 1}\nb: &b {x: 2, z: 2}\nc: {<<: [*a, *b], y: 3}\n")
    assert data["c"] == {"x": 1, "y": 3, "z": 2}


def test_a_duplicate_key_is_an_error_with_both_lines(tmp_path):
    with pytest.raises(ProtocolError) as exc:
        _load(tmp_path, "name: a\nseed: 1\nconditions: {C0: {}, C0: {catch: true}}\nseed: 2\n")
    assert exc.value.issues == [
        f"{tmp_path / 'f.yaml'}:3: conditions.C0: duplicate key 'C0' (first at line 3, again at line 3)",
        f"{tmp_path / 'f.yaml'}:4: seed: duplicate key 'seed' (first at line 2, again at line 4)",
    ]


def test_a_plain_exponent_is_a_number_and_a_quoted_one_text(tmp_path):
    data, _ = _load(tmp_path, "a: 1e-3\nb: '1e-3'\nc: -2E5\nd: 1.5e3\ne: e5\n1e5: key\n")
    assert data == {"a": 1e-3, "b": "1e-3", "c": -2e5, "d": 1500.0, "e": "e5", "1e5": "key"}


def test_a_byte_order_mark_is_accepted(tmp_path):
    data, _ = _load(tmp_path, "\ufeffname: x\n".encode())
    assert data == {"name": "x"}


def _nested(depth: int) -> str:
    return "z: " + "[" * (depth - 1) + "]" * (depth - 1) + "\n"  # the top mapping is one level


def test_nesting_up_to_the_limit_loads(tmp_path):
    data, _ = _load(tmp_path, _nested(MAX_DEPTH))
    with pytest.raises(ProtocolError, match=f"nested more than {MAX_DEPTH} levels deep"):
        _load(tmp_path, _nested(MAX_DEPTH + 1))


def test_aliases_expand_up_to_the_node_limit(tmp_path):
    # 1 + 1 + 100 lists of 100 x 1 alias expansions: far below MAX_NODES
    ok = "a: &a [" + ", ".join(["1"] * 100) + "]\nb: [" + ", ".join(["*a"] * 100) + "]\n"
    data, _ = _load(tmp_path, ok)
    assert len(data["b"]) == 100 and data["b"][0] == data["a"]
    big = "a: &a [" + ", ".join(["1"] * 1000) + "]\nb: [" + ", ".join(["*a"] * 101) + "]\n"
    assert 1000 * 101 > MAX_NODES
    with pytest.raises(ProtocolError, match="aliases are expanded"):
        _load(tmp_path, big)


def test_a_file_of_exactly_the_size_limit_loads(tmp_path):
    head = "name: x\n"
    data, _ = _load(tmp_path, head + "#" * (MAX_FILE_BYTES - len(head) - 1) + "\n")
    assert data == {"name": "x"}
    with pytest.raises(ProtocolError, match="1 MiB"):
        _load(tmp_path, head + "#" * (MAX_FILE_BYTES - len(head)) + "\n")


def test_a_path_with_a_newline_is_shown_quoted_on_one_line(tmp_path):
    with pytest.raises(ProtocolError) as exc:
        load_yaml_with_lines(tmp_path / "a\nb.yaml")
    assert "\n" not in str(exc.value) and "'" in str(exc.value)


def test_set_values_follow_the_file_rules():
    import yaml

    from psychoclick.experiment.protocol import parse_overrides

    assert parse_overrides(["stimulus.f2_n=1e-3", "name='1e-3'", "design.practice=[C1, C0]"]) == {
        "stimulus.f2_n": 1e-3, "name": "1e-3", "design.practice": ["C1", "C0"]}
    # invalid YAML is PyYAML's error (the command names its --set item); the bounds are ours
    for bad in ("a=*x", "a=[1", "a=!!python/object:os.system x"):
        with pytest.raises(yaml.YAMLError):
            parse_overrides([bad])
    bomb = "a=[&a [" + ", ".join(["1"] * 1000) + "], [" + ", ".join(["*a"] * 200) + "]]"
    for bad, words in (("a={x: 1, x: 2}", "duplicate key 'x'"), ("a=&r [*r]", "recursive"),
                       ("a=" + "[" * 40 + "]" * 40, "nested more than"), (bomb, "aliases")):
        with pytest.raises(ProtocolError, match=words) as exc:
            parse_overrides([bad])
        assert str(exc.value).startswith("--set a") and "\n" not in str(exc.value)
