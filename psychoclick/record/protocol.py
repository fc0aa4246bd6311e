"""The facts of a session's protocol.yaml, read once for psychoclick and analysis/ alike.

A session's ``protocol.yaml`` is the resolved protocol it ran (every default filled in, the
population inlined, every condition listed; :mod:`psychoclick.experiment` writes it, and a
resume runs from it). Its other readers need a few facts of it as data, not the protocol
object: the report which conditions are catch trials, their order, the reference table, the
adaptive design and the design fingerprint; ``verify`` the seed and the participants; the
PsychoPy export the condition order. :func:`parse_protocol` reads them from the plain mapping
(no schema: a protocol.yaml beside data recorded elsewhere may hold no more than
``conditions``), by the rules of every YAML file psychoclick reads
(:mod:`psychoclick.yaml_lines`: bounded, keys unique, ``1e-3`` a number).

A fact the file leaves out is None or empty. A fact it gives in a form that cannot be used
is a :class:`~psychoclick.errors.ProtocolError` of one line, ``FILE:LINE: 'field' rule (got
VALUE)``; the adaptive procedures are built by :func:`psychoclick.adaptive.procedure_from_config`,
the one parser of a procedure's settings, whose message follows the field. The seed and the
participants are read as written (None where the file does not say): their readers judge
them.

The base layer: this module imports the rest of psychoclick only for its errors, the names
rule and the adaptive procedures (only when the file has an adaptive design: they pull
scipy).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from psychoclick.errors import ProtocolError
from psychoclick.names import default_participant_ids
from psychoclick.record.format import REFERENCE_STATISTICS
from psychoclick.yaml_lines import Loc, decode_text, parse_yaml, shown_path

if TYPE_CHECKING:
    from psychoclick.adaptive.design import AdaptiveDesign

#: keys of a resolved protocol that do not change the simulated study: left out of the
#: design fingerprint
NOT_IN_FINGERPRINT = ("seed", "description", "reference")
#: the most participants a ``count`` may give (the protocol rule: 1 to 1000, with room)
_MAX_COUNT = 100_000
#: the longest a value or a message of the procedure parser is shown
_LIMIT = 80
_MESSAGE_LIMIT = 300


@dataclass(frozen=True, kw_only=True)
class Reference:
    """A table to compare Table 1 against (a protocol's ``reference``): per condition, the
    statistics of :data:`~psychoclick.record.format.REFERENCE_STATISTICS` it gives."""

    source: str
    table: Mapping[str, Mapping[str, float]]


@dataclass(frozen=True, kw_only=True)
class RecordedProtocol:
    """What :func:`parse_protocol` read (module docstring)."""

    #: the file as its messages name it
    where: str
    #: the sha256 of the bytes read
    sha256: str
    #: the parsed YAML, a plain mapping (empty for a file without a document)
    document: Mapping[str, Any] = field(repr=False)
    name: str | None
    #: as written (an integer in a protocol psychoclick wrote); None if absent
    seed: Any
    #: the participants the protocol lists (its ``ids``, or the ids of its ``count``); None
    #: where it does not say
    participant_ids: tuple[str, ...] | None
    #: the condition names, in the protocol's order
    conditions: tuple[str, ...]
    #: condition -> is it a catch condition, for the conditions that say
    catch: Mapping[str, bool]
    reference: Reference | None
    adaptive: AdaptiveDesign | None

    @property
    def fingerprint(self) -> str | None:
        """The design fingerprint (:func:`design_fingerprint`), or None when the document
        has a value JSON cannot hold (a NaN, a date)."""
        try:
            return design_fingerprint(self.document)
        except (TypeError, ValueError):
            return None


def design_fingerprint(document: Mapping[str, Any]) -> str:
    """sha256 of a resolved protocol's content without its seed, description and reference:
    canonical JSON (sorted keys) of the parsed YAML, so that formatting and comments do not
    count. A model prediction (``psychoclick.simulate.predictions``) carries the fingerprint
    of the protocol it simulated; the report shows it for a session whose protocol.yaml has
    the same one. TypeError or ValueError for a value JSON cannot hold."""
    design = {k: v for k, v in document.items() if k not in NOT_IN_FINGERPRINT}
    text = json.dumps(design, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def parse_protocol(data: bytes, *, where: str) -> RecordedProtocol:
    """The facts of a protocol.yaml's bytes (read by the caller, confined and bounded:
    :mod:`psychoclick.record.files`); ``where`` names the file in the messages. Raises
    :class:`ProtocolError` of one line (module docstring)."""
    where = shown_path(where)
    text = decode_text(data, name=where, what="protocol")
    try:
        document, lines = parse_yaml(text, name=where, what="protocol")
    except ProtocolError as exc:
        issues = exc.issues or [str(exc)]
        more = f" (and {len(issues) - 1} more)" if len(issues) > 1 else ""
        raise ProtocolError(issues[0] + more) from None
    if document is None:
        document = {}
    if not isinstance(document, Mapping):
        raise ProtocolError(f"{where}: must be a mapping (got {type(document).__name__})")
    at = _Where(where, lines)
    names, catch = _conditions(document.get("conditions"), at)
    name = document.get("name")
    design = document.get("design")
    return RecordedProtocol(
        where=where,
        sha256=hashlib.sha256(data).hexdigest(),
        document=document,
        name=None if name is None else str(name),
        seed=document.get("seed"),
        participant_ids=_participant_ids(document.get("participants")),
        conditions=names,
        catch=catch,
        reference=_reference(document.get("reference"), at),
        adaptive=_adaptive(design.get("adaptive") if isinstance(design, Mapping) else None, at),
    )


class _Where:
    """``FILE:LINE`` of a field, from the lines the YAML reader kept."""

    def __init__(self, where: str, lines: Mapping[Loc, int]):
        self.where, self.lines = where, lines

    def __call__(self, *loc: str | int) -> str:
        for end in range(len(loc), -1, -1):  # the field's line, else its nearest parent's
            line = self.lines.get(tuple(loc[:end]))
            if line:
                return f"{self.where}:{line}"
        return self.where


def _shown(value: object) -> str:
    """``repr(value)`` on one line, cut to :data:`_LIMIT` characters."""
    text = repr(value[: _LIMIT + 1] if isinstance(value, str) else value)
    return text if len(text) <= _LIMIT else text[: _LIMIT - 3] + "..."


def _cut(text: object, limit: int = _LIMIT) -> str:
    one_line = " ".join(str(text)[: limit + 1].split())
    return one_line if len(one_line) <= limit else one_line[: limit - 3] + "..."


def _conditions(conditions: Any, at: _Where) -> tuple[tuple[str, ...], dict[str, bool]]:
    """The condition names in order and the catch flags of those that give one.

    ``conditions`` is a mapping NAME: {...} (psychoclick's), or a list of specs with a
    ``name`` (data recorded elsewhere)."""
    if conditions is None:
        return (), {}
    if isinstance(conditions, Mapping):
        specs = [((k,), str(k), v) for k, v in conditions.items()]
    elif isinstance(conditions, list):
        specs = []
        for position, spec in enumerate(conditions):
            if not isinstance(spec, Mapping) or "name" not in spec:
                raise ProtocolError(
                    f"{at('conditions', position)}: 'conditions[{position}]' needs a 'name' field"
                )
            specs.append(((position,), str(spec["name"]), spec))
    else:
        raise ProtocolError(
            f"{at('conditions')}: 'conditions' must be a mapping of NAME: {{...}} "
            f"(got {type(conditions).__name__})"
        )
    names, catch = [], {}
    for loc, name, spec in specs:
        names.append(name)
        if isinstance(spec, Mapping) and "catch" in spec:
            if not isinstance(spec["catch"], bool):
                raise ProtocolError(
                    f"{at('conditions', *loc, 'catch')}: 'conditions.{_cut(name)}.catch' must "
                    f"be true or false (got {_shown(spec['catch'])})"
                )
            catch[name] = spec["catch"]
    return tuple(names), catch


def _participant_ids(participants: Any) -> tuple[str, ...] | None:
    if not isinstance(participants, Mapping):
        return None
    ids = participants.get("ids")
    if isinstance(ids, list):
        return tuple(str(p) for p in ids)
    count = participants.get("count")
    if isinstance(count, int) and not isinstance(count, bool) and 0 < count <= _MAX_COUNT:
        return tuple(default_participant_ids(count))
    return None


def _reference(block: Any, at: _Where) -> Reference | None:
    if block is None:
        return None
    if not isinstance(block, Mapping) or not isinstance(block.get("table"), Mapping):
        raise ProtocolError(
            f"{at('reference')}: 'reference' must be a mapping with a 'table' mapping"
        )
    table: dict[str, dict[str, float]] = {}
    for condition, row in block["table"].items():
        here = f"reference.table.{_cut(condition)}"
        if not isinstance(row, Mapping):
            raise ProtocolError(f"{at('reference', 'table', condition)}: '{here}' must be a mapping")
        parsed: dict[str, float] = {}
        for key, value in row.items():
            line = at("reference", "table", condition, key)
            if key not in REFERENCE_STATISTICS:
                raise ProtocolError(
                    f"{line}: '{here}.{_cut(key)}' is not a Table 1 statistic (allowed: "
                    f"{', '.join(REFERENCE_STATISTICS)})"
                )
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ProtocolError(f"{line}: '{here}.{key}' must be a number (got {_shown(value)})")
            parsed[key] = float(value)
        table[str(condition)] = parsed
    return Reference(source=str(block.get("source", "")), table=table)


def _adaptive(block: Any, at: _Where) -> AdaptiveDesign | None:
    """``design.adaptive``: its procedures built by the one parser of their settings."""
    if block is None:
        return None
    from psychoclick.adaptive.design import AdaptiveDesign

    base = ("design", "adaptive")
    if not isinstance(block, Mapping) or not isinstance(block.get("procedures"), Mapping):
        raise ProtocolError(f"{at(*base)}: 'design.adaptive' must be a mapping with 'procedures'")
    for key in ("condition", "parameter"):
        if not isinstance(block.get(key), str):
            raise ProtocolError(
                f"{at(*base, key)}: 'design.adaptive.{key}' must be a string "
                f"(got {_shown(block.get(key))})"
            )
    catch = block.get("catch_condition")
    if catch is not None and not isinstance(catch, str):
        raise ProtocolError(
            f"{at(*base, 'catch_condition')}: 'design.adaptive.catch_condition' must be a "
            f"string or null (got {_shown(catch)})"
        )
    interleave = block.get("interleave", "random")
    if interleave not in ("random", "sequential"):
        raise ProtocolError(
            f"{at(*base, 'interleave')}: 'design.adaptive.interleave' must be random or "
            f"sequential (got {_shown(interleave)})"
        )
    every = block.get("catch_every")
    if every is not None and (isinstance(every, bool) or not isinstance(every, int) or every < 1):
        raise ProtocolError(
            f"{at(*base, 'catch_every')}: 'design.adaptive.catch_every' must be a positive "
            f"integer or null (got {_shown(every)})"
        )
    procedures, conditions = {}, {}
    for name, config in block["procedures"].items():
        here = f"design.adaptive.procedures.{_cut(name)}"
        line = at(*base, "procedures", name)
        if not isinstance(config, Mapping):
            raise ProtocolError(f"{line}: '{here}' must be a mapping (got {_shown(config)})")
        condition = config.get("condition", block["condition"])
        if not isinstance(condition, str):
            raise ProtocolError(
                f"{at(*base, 'procedures', name, 'condition')}: '{here}.condition' must be a "
                f"string (got {_shown(condition)})"
            )
        procedures[str(name)] = _procedure(config, line, here)
        conditions[str(name)] = condition
    return AdaptiveDesign(
        condition=block["condition"],
        parameter=block["parameter"],
        procedures=procedures,
        procedure_conditions=conditions,
        interleave=interleave,
        catch_condition=catch,
        catch_every=every,
    )


def _procedure(config: Mapping[str, Any], line: str, here: str):
    from psychoclick.adaptive.config import procedure_from_config  # scipy: only here

    try:
        return procedure_from_config({k: v for k, v in config.items() if k != "condition"})
    except (ProtocolError, TypeError, ValueError) as exc:  # ParameterError is a ValueError
        raise ProtocolError(f"{line}: '{here}': {_cut(exc, _MESSAGE_LIMIT)}") from None
