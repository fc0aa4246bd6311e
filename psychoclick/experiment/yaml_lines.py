"""YAML loading that remembers where every value came from (file:line for error messages)."""

from __future__ import annotations

from pathlib import Path

import yaml

from psychoclick.errors import ProtocolError

Loc = tuple[str | int, ...]


def _build(node, path: Loc, lines: dict[Loc, int]):
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out = {}
        for k, v in node.value:
            key = _scalar(k)
            out[key] = _build(v, path + (key,), lines)
            lines[path + (key,)] = k.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(v, path + (i,), lines) for i, v in enumerate(node.value)]
    return _scalar(node)


def _scalar(node):
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def load_yaml_with_lines(path: Path) -> tuple[object, dict[Loc, int]]:
    """(data, {path tuple: line}) or a ProtocolError with one clear line."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ProtocolError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ProtocolError(f"{path}: is a directory, not a protocol file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{path}: cannot read ({exc})") from None
    for i, line in enumerate(text.splitlines(), start=1):
        stripped = line.lstrip(" ")
        if stripped.startswith("\t"):
            raise ProtocolError(f"{path}:{i}: a tab is used for indentation; YAML needs spaces")
    if not text.strip() or all(ln.strip().startswith("#") or not ln.strip() for ln in text.splitlines()):
        raise ProtocolError(f"{path}: the file is empty; a protocol is a YAML mapping (see the README)")
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise ProtocolError(f"{where}: not valid YAML: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise ProtocolError(f"{path}: not valid YAML: {exc}") from None
    if node is None:
        raise ProtocolError(f"{path}: the file is empty; a protocol is a YAML mapping (see the README)")
    lines: dict[Loc, int] = {}
    try:
        data = _build(node, (), lines)
    except yaml.YAMLError as exc:
        raise ProtocolError(f"{path}: not valid YAML: {exc}") from None
    return data, lines
