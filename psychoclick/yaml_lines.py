"""YAML loading that remembers where every value came from (file:line for error messages),
bounded against hostile input.

Every YAML file psychoclick reads (protocols, plate files, population files) comes through
:func:`load_yaml_with_lines`. A file must be a regular file of at most
:data:`MAX_FILE_BYTES`, UTF-8 text, nested at most :data:`MAX_DEPTH` deep, and hold at most
:data:`MAX_NODES` values once aliases are expanded (a "billion laughs" file expands 9^9
times). Keys are plain text and unique (PyYAML lets the last of two equal keys win
silently); ``<<`` merge keys work as YAML 1.1 defines them; a recursive alias, a complex
key (``? [a, b]``) or an unknown tag is an error with its line. Every problem is one line,
``FILE:LINE: field.path: rule``, and all of them are reported at once.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import yaml

from psychoclick.errors import ProtocolError

Loc = tuple[str | int, ...]

#: the largest YAML file read (a protocol is a few kB; the shipped ones are under 2 kB)
MAX_FILE_BYTES = 1 << 20
#: the deepest nesting (a protocol needs 6: design.adaptive.procedures.NAME.step_sizes.0)
MAX_DEPTH = 32
#: the most values (scalars, lists, mappings) after aliases are expanded
MAX_NODES = 100_000

_WORD = re.compile(r"[A-Za-z0-9_@-]+")
_MERGE_TAG = "tag:yaml.org,2002:merge"
_STR_TAG = "tag:yaml.org,2002:str"
#: YAML 1.2's float with an exponent and no dot (1e-3), which YAML 1.1 reads as text
_EXPONENT = re.compile(r"[-+]?([0-9]+(\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+")
_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
#: numbers YAML 1.1 (PyYAML) and YAML 1.2 (and every other reader of the file) read
#: differently: a leading zero (017: octal 15 in 1.1, 17 in 1.2), sexagesimal (1:30: 90 in
#: 1.1, text in 1.2), digit separators (1_000: 1000 in 1.1, text in 1.2)
_AMBIGUOUS_NUMBER = re.compile(r"[-+]?0[0-7_]+|[-+]?0b[01_]+|.*:.*|.*_.*")
_COLLECTION_TAGS = {yaml.MappingNode: "tag:yaml.org,2002:map",
                    yaml.SequenceNode: "tag:yaml.org,2002:seq"}
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when built with it


class _TooMany(Exception):
    """More than MAX_NODES values: stop expanding at once."""


def shown_path(path: str | Path) -> str:
    """A path as messages show it: as is, or quoted if it holds a newline or a control
    character (a message is one line)."""
    text = str(path)
    return text if text.isprintable() else repr(text)


def format_loc(loc: Loc) -> str:
    """``design.parametric.levels.0``; a key that is not a plain word is quoted."""
    return ".".join(str(p) if isinstance(p, int) or _WORD.fullmatch(p) else repr(p)
                    for p in loc) or "(top level)"


def _where(name: str, line: int | None) -> str:
    return f"{name}:{line}" if line else name


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def read_text(path: Path, *, what: str, error: type[Exception] = ProtocolError) -> str:
    """The text of a regular file of at most MAX_FILE_BYTES, or ``error`` with one line.

    The file is stat-ed before it is opened: a FIFO or a device would block or never end."""
    name = shown_path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{name}: cannot read {what} file (no such file)") from None
    except OSError as exc:
        raise error(f"{name}: cannot read {what} file ({exc.strerror})") from None
    except ValueError:  # a NUL byte in the path
        raise error(f"{name}: not a valid file name (it holds a NUL byte)") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{name}: is a directory, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{name}: not a regular file (a pipe, socket or device); a {what} file "
                    f"must be a plain file")
    if st.st_size > MAX_FILE_BYTES:
        raise error(f"{name}: {st.st_size} bytes, more than the {MAX_FILE_BYTES} bytes (1 MiB) "
                    f"a {what} file may have")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise error(f"{name}: cannot read {what} file ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:  # grew since the stat
        raise error(f"{name}: more than the {MAX_FILE_BYTES} bytes (1 MiB) a {what} file may have")
    return decode_text(data, name=name, what=what, error=error)


def decode_text(data: bytes, *, name: str, what: str,
                error: type[Exception] = ProtocolError) -> str:
    """The UTF-8 text of a file's bytes, or ``error`` with one line naming the line of the
    first byte that is not UTF-8 or the first control character YAML does not allow."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"{name}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                    f"{exc.start}); a {what} file is YAML text") from None
    bad = yaml.reader.Reader.NON_PRINTABLE.search(text)
    if bad:
        line = text.count("\n", 0, bad.start()) + 1
        raise error(f"{name}:{line}: a control character (U+{ord(bad.group()):04X}) that YAML "
                    f"does not allow; a {what} file is text")
    return text


def _check_depth(text: str, name: str, error: type[Exception], loader=_Loader) -> None:
    """Nesting deeper than MAX_DEPTH is refused before composing: PyYAML's composer
    recurses once per level (5,000 levels overflow the stack). The event parser does not."""
    depth = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise error(f"{name}:{event.start_mark.line + 1}: nested more than {MAX_DEPTH} "
                            f"levels deep")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


class _Builder:
    """Python data from a composed node graph, with the line of every path and every
    problem found (not only the first)."""

    def __init__(self) -> None:
        self.lines: dict[Loc, int] = {}
        self.problems: list[tuple[int, Loc, str]] = []
        self.count = 0
        self.constructor = yaml.constructor.SafeConstructor()

    def problem(self, node, loc: Loc, message: str) -> None:
        self.problems.append((node.start_mark.line + 1, loc, message))

    def build(self, node, loc: Loc, depth: int, active: frozenset[int]):
        self.count += 1
        if self.count > MAX_NODES:
            raise _TooMany
        self.lines[loc] = node.start_mark.line + 1
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, loc)
        if id(node) in active:
            self.problem(node, loc, "an alias refers to a list or mapping that contains it "
                                    "(a recursive structure)")
            return None
        if depth >= MAX_DEPTH:  # reachable through aliases only; plain nesting is checked first
            self.problem(node, loc, f"nested more than {MAX_DEPTH} levels deep (through aliases)")
            return None
        if node.tag != _COLLECTION_TAGS[type(node)]:
            self.problem(node, loc, f"unsupported tag {node.tag!r}")
            return None
        active = active | {id(node)}
        if isinstance(node, yaml.SequenceNode):
            return [self.build(v, loc + (i,), depth + 1, active) for i, v in enumerate(node.value)]
        return self.mapping(node, loc, depth, active)

    def scalar(self, node, loc: Loc, *, key: bool = False):
        if (not key and not node.style and node.tag in (_INT_TAG, _FLOAT_TAG)
                and _AMBIGUOUS_NUMBER.fullmatch(node.value)):
            read = self.constructor.construct_object(node, deep=True)
            v = node.value
            other = (f"{int(v.replace('_', ''), 10)}" if ":" not in v and "_" not in v
                     and "b" not in v else f"the text {v!r}")
            self.problem(node, loc, f"an ambiguous number {v!r}: YAML 1.1 reads it as "
                                    f"{read!r}, YAML 1.2 as {other}; write the number without "
                                    f"leading zeros, ':' or '_' (or quote it for text)")
            return None
        if not key and node.tag == _STR_TAG and not node.style and _EXPONENT.fullmatch(node.value):
            # YAML 1.1 reads 1e-3 (no dot) as text; YAML 1.2 and every reader of this file
            # mean a number. Quoted, it stays text.
            return float(node.value)
        try:
            return self.constructor.construct_object(node, deep=True)
        except yaml.YAMLError as exc:
            self.problem(node, loc, f"cannot read the value {node.value[:40]!r} "
                                    f"({_one_line(getattr(exc, 'problem', None) or exc)})")
        except Exception:  # noqa: BLE001 - PyYAML's constructors raise anything on bad input
            tag = node.tag.replace("tag:yaml.org,2002:", "!!")
            self.problem(node, loc, f"cannot read the value {node.value[:40]!r}: not a valid {tag}")
        return None

    def mapping(self, node, loc: Loc, depth: int, active: frozenset[int]) -> dict:
        out: dict = {}
        explicit = []
        for k, v in node.value:
            if k.tag == _MERGE_TAG:
                # YAML 1.1 merge: keys of the merged mappings, the first one winning, then the
                # explicit keys over them (in any order in the file)
                sources = v.value if isinstance(v, yaml.SequenceNode) else [v]
                if not all(isinstance(s, yaml.MappingNode) for s in sources):
                    self.problem(v, loc, "'<<' (merge) takes a mapping or a list of mappings")
                    continue
                for src in reversed(sources):
                    if id(src) in active:
                        self.problem(src, loc, "'<<' merges a mapping into itself (recursive)")
                        continue
                    own_line = self.lines[loc]
                    merged = self.build(src, loc, depth, active)
                    self.lines[loc] = own_line  # the merging mapping's line, not the source's
                    out.update(merged if isinstance(merged, dict) else {})
            else:
                explicit.append((k, v))
        first_line: dict[str, int] = {}
        for k, v in explicit:
            if not isinstance(k, yaml.ScalarNode):
                self.problem(k, loc, "a key must be plain text, not a list or mapping")
                continue
            key = self.scalar(k, loc, key=True)
            if not isinstance(key, str):
                self.problem(k, loc, f"a key must be text (got {key!r}); quote it: '{k.value}'")
                continue
            line = k.start_mark.line + 1
            if key in first_line:
                self.problem(k, loc + (key,), f"duplicate key {key!r} (first at line "
                                              f"{first_line[key]}, again at line {line})")
                continue
            first_line[key] = line
            out[key] = self.build(v, loc + (key,), depth + 1, active)
            self.lines[loc + (key,)] = line
        return out


def _format(name: str, line: int, loc: Loc, message: str) -> str:
    return f"{name}:{line}: {format_loc(loc)}: {message}"


def _raise(error: type[Exception], lines: list[str]):
    message = "\n".join(lines)
    if issubclass(error, ProtocolError):
        raise error(message, issues=lines)
    raise error(message)


def _compose_and_build(text: str, name: str, what: str, error: type[Exception]):
    """(data, lines) of YAML ``text`` (None for no document), every problem one line."""
    try:
        _check_depth(text, name, error)
        node = yaml.compose(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        reason = _one_line(exc.problem or exc.context)
        raise error(f"{_where(name, mark.line + 1 if mark else None)}: not valid YAML: {reason}") from None
    except yaml.YAMLError as exc:
        raise error(f"{name}: not valid YAML: {_one_line(exc)}") from None
    if node is None:
        return None, {}
    builder = _Builder()
    try:
        data = builder.build(node, (), 0, frozenset())
    except _TooMany:
        raise error(f"{name}: more than {MAX_NODES} values once aliases are expanded (an alias "
                    f"bomb?); a {what} needs a few hundred") from None
    if builder.problems:
        _raise(error, [_format(name, *p) for p in sorted(builder.problems, key=lambda p: p[0])])
    return data, builder.lines


def load_yaml_with_lines(path: Path, *, what: str = "protocol",
                         error: type[Exception] = ProtocolError) -> tuple[object, dict[Loc, int]]:
    """(data, {path tuple: line}) or ``error`` with one line per problem (a ProtocolError
    also lists them in ``issues``). ``what`` names the kind of file in the messages."""
    path = Path(path)
    name = shown_path(path)
    data, lines = parse_yaml(read_text(path, what=what, error=error), name=name, what=what,
                             error=error)
    if data is None and not lines:
        raise error(f"{name}: the file is empty; a {what} file is a YAML mapping (see the README)")
    return data, lines


def parse_yaml(text: str, *, name: str, what: str = "protocol",
               error: type[Exception] = ProtocolError) -> tuple[object, dict[Loc, int]]:
    """(data, {path tuple: line}) of a file's text (:func:`decode_text`) read by the rules
    of :func:`load_yaml_with_lines`, for a caller that read the bytes itself (a session's
    file, read confined); (None, {}) for a file without a document (empty, comments)."""
    for i, line in enumerate(text.splitlines(), start=1):
        stripped = line.lstrip(" ")
        if stripped.startswith("\t"):
            raise error(f"{name}:{i}: a tab is used for indentation; YAML needs spaces")
    if all(ln.strip().startswith("#") or not ln.strip() for ln in text.splitlines()):
        return None, {}
    data, lines = _compose_and_build(text, name, f"{what} file", error)
    return (None, {}) if data is None and not lines else (data, lines)


def parse_value(text: str, *, where: str) -> object:
    """One YAML value from a command line (``--set FIELD=VALUE``), read by the rules of a
    file: ``1e-3`` a number, nesting and alias expansion bounded, keys unique and text.
    Invalid YAML (syntax, an unknown tag) raises PyYAML's own error, which the command
    reports with its ``--set`` item; the bounds raise a ProtocolError naming ``where``."""
    name = shown_path(where)
    _check_depth(text, name, ProtocolError, loader=yaml.SafeLoader)
    yaml.safe_load(text)  # PyYAML's errors, as before (no expansion: aliases stay shared)
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    if node is None:
        return None
    builder = _Builder()
    try:
        value = builder.build(node, (), 0, frozenset())
    except _TooMany:
        raise ProtocolError(f"{name}: more than {MAX_NODES} values once aliases are expanded") from None
    if builder.problems:
        raise ProtocolError(f"{name}: {builder.problems[0][2]}")
    return value
