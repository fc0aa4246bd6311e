"""Where a session's results stand in what the participant model predicts for its protocol.

A *prediction file* (``psychoclick/participant/data/predictions/*.json``, written by
``python -m psychoclick.simulate.predictions``) holds, for one protocol, the statistics of N
simulated replications of its whole study: new participants drawn from the protocol's
population, each pressing through the simulated device and answering by the participant
model, exactly as a session runs. Per replication and condition it keeps Table 1's median,
std and mean success rate (%). A session's Table 1 is then placed among them: the mid-rank
percentile of each statistic, the predicted 5-95 % range, and whether fewer than 5 % of the
simulated studies are as extreme (in either direction). A statistic outside that range is
what the model does not explain (issue 24 item 7: the paper's seed gives C1 std 19.3, above
the model's 95th percentile).

A prediction applies to a session when the session ran the protocol it was made for: the
*design fingerprint* of the session's ``protocol.yaml`` (every default filled in, the
population inlined; psychoclick writes it) equals the prediction's. The fingerprint leaves out
what does not change the simulated study: the seed (replications draw their own), the
description and the reference table (``psychoclick.record.protocol.design_fingerprint``:
the writer of a prediction computes it the same way). Only a session's protocol.yaml and this
module's files are read.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.errors import ReportError
from analysis.text import cut, shown
from psychoclick.errors import PsychoclickError
from psychoclick.record.files import SMALL_FILE_BYTES
from psychoclick.record.protocol import parse_protocol

SCHEMA = "psychoclick-prediction/1"
#: the Table 1 statistics a prediction places, in the order shown
STATISTICS = ("median_pct", "std_pct", "mean_pct")
_STATISTIC_NAMES = {"median_pct": "median", "std_pct": "std", "mean_pct": "mean"}
#: a statistic is outside the predicted range when fewer simulated studies than this are as
#: extreme on its side (the 5-95 % range)
TAIL = 0.05


def protocol_fingerprint(path: Path) -> str | None:
    """The design fingerprint of a protocol.yaml (psychoclick.record.protocol, which
    psychoclick uses when it writes a prediction), or None if it is missing or unreadable
    (the loader reports an unreadable protocol itself)."""
    from analysis.io import read_input

    try:  # a session's file: read confined and bounded, as every input of the report
        data = read_input(path, max_bytes=SMALL_FILE_BYTES)
        return parse_protocol(data, where=str(path)).fingerprint
    except (ReportError, PsychoclickError):
        return None


@dataclass(frozen=True, kw_only=True)
class Prediction:
    """A prediction file, read: per condition and statistic, the value of every replication."""

    path: Path
    protocol: str
    fingerprint: str
    replicates: int
    participants: int
    seed: int
    command: str
    generated_with: str
    values: Mapping[str, Mapping[str, np.ndarray]]  # condition -> statistic -> (replicates,)


def read_prediction(path: Path | str) -> Prediction:
    """Read and check a prediction file; :class:`ReportError` naming the file and the field."""
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ReportError(f"{path}: cannot read the prediction file ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: not a JSON prediction file ({cut(exc, 200)})") from None
    if not isinstance(document, Mapping) or document.get("schema") != SCHEMA:
        got = document.get("schema") if isinstance(document, Mapping) else document
        raise ReportError(f"{path}: 'schema' must be {SCHEMA!r} (got {shown(got)})")

    def field(name: str, kind: type) -> Any:
        value = document.get(name)
        if isinstance(value, bool) or not isinstance(value, kind):
            what = {int: "an integer", str: "a string", dict: "a mapping"}[kind]
            raise ReportError(f"{path}: '{name}' must be {what} (got {shown(value)})")
        return value

    replicates = field("replicates", int)
    statistics = field("statistics", dict)
    values: dict[str, dict[str, np.ndarray]] = {}
    for condition, by_statistic in statistics.items():
        if not isinstance(by_statistic, Mapping):
            raise ReportError(f"{path}: 'statistics.{cut(condition)}' must be a mapping")
        values[str(condition)] = {}
        for statistic in STATISTICS:
            raw = by_statistic.get(statistic)
            array = np.asarray(raw if isinstance(raw, list) else [], dtype=float)
            if array.shape != (replicates,) or not np.isfinite(array).all():
                raise ReportError(
                    f"{path}: 'statistics.{cut(condition)}.{statistic}' must hold "
                    f"{replicates} finite numbers (one per replication)"
                )
            values[str(condition)][statistic] = array
    return Prediction(
        path=path,
        protocol=field("protocol", str),
        fingerprint=field("fingerprint", str),
        replicates=replicates,
        participants=field("participants", int),
        seed=field("seed", int),
        command=field("command", str),
        generated_with=str(document.get("generated_with", "")),
        values=values,
    )


def matching_prediction(
    predictions: Sequence[Prediction], fingerprints: Sequence[str | None], names: Sequence[str]
) -> tuple[Prediction | None, str | None]:
    """The prediction that applies to the report's sources, and a note when none does although
    one was made for a protocol of that name (the session's protocol differs from it).

    It applies to a report of one source whose protocol's fingerprint is the prediction's: a
    pooled report of several sessions is a study of more participants than was simulated.
    """
    if len(fingerprints) != 1 or fingerprints[0] is None:
        return None, None
    for prediction in predictions:
        if prediction.fingerprint == fingerprints[0]:
            return prediction, None
    same_name = [p for p in predictions if p.protocol in names]
    if same_name:
        return None, (
            f"the model's prediction for protocol {same_name[0].protocol} "
            f"({same_name[0].path.name}) is not shown: this session's protocol.yaml differs "
            f"from the protocol it was made for (other settings, population or plate)"
        )
    return None, None


def where_it_stands(prediction: Prediction, table1: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Each condition's Table 1 median, std and mean among the prediction's replications.

    Per statistic: the session's value, the predicted median and 2.5/5/95/97.5 % quantiles,
    the mid-rank percentile (ties count half: a median is often tied with many replications),
    the fractions of replications at or below and at or above it, and ``position``: "below"
    or "above" when that fraction is under :data:`TAIL` on its side, else "within".
    """
    rows = []
    for row in table1:
        condition = str(row["condition"])
        if condition not in prediction.values:
            continue
        for statistic in STATISTICS:
            observed = row.get(statistic)
            if observed is None or not math.isfinite(float(observed)):
                continue
            observed = float(observed)
            values = prediction.values[condition][statistic]
            # Compared at the precision Table 1 shows, so that float noise in a std is no tie
            # breaker: 6.32455532 and 6.324555320000001 are the same value.
            rounded, target = np.round(values, 9), round(observed, 9)
            at_or_below = float(np.mean(rounded <= target))
            at_or_above = float(np.mean(rounded >= target))
            below, tied = float(np.mean(rounded < target)), float(np.mean(rounded == target))
            q = np.quantile(values, [0.025, 0.05, 0.5, 0.95, 0.975])
            position = (
                "below" if at_or_below < TAIL else "above" if at_or_above < TAIL else "within"
            )
            rows.append(
                {
                    "condition": condition,
                    "statistic": statistic,
                    "name": _STATISTIC_NAMES[statistic],
                    "observed": observed,
                    "q025": float(q[0]),
                    "q05": float(q[1]),
                    "q50": float(q[2]),
                    "q95": float(q[3]),
                    "q975": float(q[4]),
                    "percentile": 100 * (below + 0.5 * tied),
                    "fraction_at_or_below": at_or_below,
                    "fraction_at_or_above": at_or_above,
                    "position": position,
                }
            )
    outside = [r for r in rows if r["position"] != "within"]
    return {
        "file": prediction.path.name,
        "protocol": prediction.protocol,
        "fingerprint": prediction.fingerprint,
        "replicates": prediction.replicates,
        "participants": prediction.participants,
        "seed": prediction.seed,
        "command": prediction.command,
        "generated_with": prediction.generated_with,
        "tail": TAIL,
        "rows": rows,
        "n_outside": len(outside),
        # The number of statistics outside the 5-95 % range by chance alone, were the model
        # right: 10 % of them (they are correlated, so this is only a guide).
        "expected_outside": 2 * TAIL * len(rows),
    }
