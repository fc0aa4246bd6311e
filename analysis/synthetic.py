"""Synthetic session directories in the ``docs/data-format.md`` layout, for tests and benchmarks.

Not a participant model (that is psychoclick's): each participant answers "yes" with a fixed
probability per condition, drawn around the paper's Table 1 values, so that the report's
numbers can be checked against direct computations.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

# P(yes) per condition near the paper's results (C2 30 %, C1 95 %, C0 about 2 % false alarms).
PAPER_P_YES = {"C0": 0.03, "C1": 0.95, "C2": 0.3}
PAPER_REFERENCE = {
    "source": "Paper Table 1",
    "table": {
        "C2": {"median_pct": 30, "std_pct": 19.11},
        "C1": {"median_pct": 100, "std_pct": 8.49, "mean_pct": 95},
        "C0": {"median_pct": 100, "std_pct": 6.32},
    },
}


def session_rows(
    *,
    participants: Sequence[str],
    repetitions: int = 10,
    p_yes: Mapping[str, float] = PAPER_P_YES,
    catch: Sequence[str] = ("C0",),
    practice: int = 2,
    session: str = "",
    seed: int = 0,
) -> pd.DataFrame:
    """Trials of a randomised block design: each block presents every condition once.

    ``session`` names the session in every row; empty (the default) stands for the
    directory's name, which :func:`write_session` writes as psychoclick does."""
    rng = np.random.default_rng(seed)
    conditions = list(p_yes)
    rows = []
    for participant in participants:
        index = 0
        for k in range(practice):
            condition = conditions[k % len(conditions)]
            rows.append(
                _row(session, participant, index, -1, condition, True, condition in catch, "yes")
                | {"seed": _trial_seed(seed, participant, index)}
            )
            index += 1
        for block in range(repetitions):
            for condition in rng.permutation(conditions):
                answer = "yes" if rng.random() < p_yes[condition] else "no"
                rows.append(
                    _row(
                        session,
                        participant,
                        index,
                        block,
                        condition,
                        False,
                        condition in catch,
                        answer,
                    )
                    | {"seed": _trial_seed(seed, participant, index)}
                )
                index += 1
    return pd.DataFrame(rows)


def _trial_seed(seed: int, participant: str, index: int) -> int:
    """A trial's device seed, as a session's seed tree gives one: the same for the same
    session seed, participant and trial, different otherwise (without drawing from the
    responses' generator)."""
    key = [seed, index, *participant.encode()]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint64)[0])


def _row(
    session: str,
    participant: str,
    index: int,
    block: int,
    condition: str,
    practice: bool,
    is_catch: bool,
    response: str,
) -> dict[str, object]:
    return {
        "session": session,
        "participant": participant,
        "trial_index": index,
        "block": block,
        "condition": condition,
        "is_practice": practice,
        "is_catch": is_catch,
        "response": response,
        "correct": response == ("no" if is_catch else "yes"),
        "stimulus_parameter": "",
        "stimulus_level": "",
    }


def write_session(
    directory: Path,
    trials: pd.DataFrame,
    *,
    protocol_name: str = "paper-table1",
    seed: int = 0,
    reference: Mapping[str, object] | None = PAPER_REFERENCE,
    catch: Sequence[str] = ("C0",),
) -> Path:
    """Write ``trials.csv``, ``protocol.yaml``, ``session.json`` and ``traces.parquet`` into
    ``directory``: a complete session that verifies (one trace sample per trial stands for
    the traces, which the report does not read)."""
    directory.mkdir(parents=True, exist_ok=True)
    if "session" in trials:
        trials = trials.assign(session=trials["session"].replace("", directory.name))
    trials.to_csv(directory / "trials.csv", index=False)
    if {"participant", "trial_index"} <= set(trials.columns):
        samples = trials[["participant", "trial_index"]].assign(t_s=0.0)
        samples.to_parquet(directory / "traces.parquet", index=False)
    conditions = list(dict.fromkeys(trials["condition"]))
    lines = [f"name: {protocol_name}", f"seed: {seed}", "conditions:"]
    lines += [f"  {c}: {{catch: {'true' if c in catch else 'false'}}}" for c in conditions]
    if reference is not None:
        lines += ["reference:", f"  source: {json.dumps(reference['source'])}", "  table:"]
        for condition, values in reference["table"].items():  # type: ignore[union-attr]
            inner = ", ".join(f"{k}: {v}" for k, v in values.items())
            lines.append(f"    {condition}: {{{inner}}}")
    (directory / "protocol.yaml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    session = {
        "session": directory.name,
        "protocol_name": protocol_name,
        "protocol_sha256": "0" * 64,
        "seed": seed,
        "versions": {"psychoclick": "synthetic"},
        "platform": "synthetic",
        "started_utc": "2026-01-01T00:00:00Z",
        "ended_utc": "2026-01-01T00:30:00Z",
        "status": "complete",
        "n_trials_planned": int(len(trials)),
    }
    (directory / "session.json").write_text(json.dumps(session, indent=2), encoding="utf-8")
    return directory
