"""Fixtures of the viewer tests: a small session in the data-format contract, and a reader
of written .rrd files (``rerun.chunk.RrdReader``).

No test opens a viewer: the viewer entry points of `psychoclick.viewer.replay` are replaced by
functions that fail the test if called.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from psychoclick.record.format import (
    SESSION_FILE,
    SETPOINT_COLUMNS,
    TRACES_FILE,
    TRIALS_FILE,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)
from psychoclick.viewer import replay

PARTICIPANTS = ("P01", "P02")
TRIALS_PER_PARTICIPANT = 3
DT_S = 1e-4
"""Sample period of the session's traces (10 kHz); tests that need it restate it."""
DRIVE_HZ = 34_200.0


# --------------------------------------------------------------------------- the session


def _trace(rng: np.random.Generator, n: int, i_f1: int, i_f2: int, i_rel: int, reverse: bool):
    t = np.arange(n) * DT_S
    state = np.zeros(n, dtype=np.int8)
    state[i_f1:], state[i_f2:], state[i_rel:] = 1, 2, 3
    ref = np.zeros((n, 4))
    ref[i_f1:i_rel, 1] = 0.3  # U_Bq
    ref[i_f1:i_rel, 2] = 0.3  # U_Ld
    if reverse:
        ref[i_f2:i_rel, 1] = -0.3  # the click reverses U_Bq
    u = ref + rng.normal(0.0, 0.01, (n, 4))
    v = 20.0 * ref / 0.3 + rng.normal(0.0, 0.5, (n, 4))
    return {
        "t_s": t,
        "force_n": np.linspace(0.0, 1.5, n) + rng.normal(0.0, 0.01, n),
        "state": state,
        **{c: ref[:, k] for k, c in enumerate(SETPOINT_COLUMNS)},
        **{c: u[:, k] for k, c in enumerate(VELOCITY_COLUMNS)},
        **{c: v[:, k] for k, c in enumerate(VOLTAGE_COLUMNS)},
        "friction_coefficient": 0.8 - 0.5 * np.abs(u[:, 1]) + rng.normal(0.0, 0.01, n),
        "lateral_force_n": 0.1 * np.sign(ref[:, 1]) + rng.normal(0.0, 0.01, n),
    }


@pytest.fixture
def session_dir(tmp_path: Path) -> Path:
    """2 participants x 3 trials of a few hundred samples, in the data-format contract."""
    rng = np.random.default_rng(7)
    directory = tmp_path / "demo-20250101T000000Z"
    directory.mkdir()
    trial_rows, traces = [], []
    for participant in PARTICIPANTS:
        for index in range(TRIALS_PER_PARTICIPANT):
            n = 400 + 50 * index
            i_f1, i_f2, i_rel = 100, 200, 300 + 20 * index
            catch = index == 0
            columns = _trace(rng, n, i_f1, i_f2, i_rel, reverse=not catch)
            traces.append(
                pd.DataFrame({"participant": participant, "trial_index": index, **columns})
            )
            response = "no" if catch else "yes"
            trial_rows.append(
                {
                    "session": directory.name,
                    "participant": participant,
                    "trial_index": index,
                    "block": index - 1,
                    "condition": "C0" if catch else "C1",
                    "is_practice": index == 0,
                    "is_catch": catch,
                    "response": response,
                    "correct": True,
                    "stimulus_parameter": "",
                    "stimulus_level": np.nan,
                    "f1_n": 0.7,
                    "f2_n": 1.2 + 0.1 * index,
                    "u_b_m_s": 0.3,
                    "u_l_m_s": 0.3,
                    "ellipse_phase_deg": 90.0,
                    "drive_frequency_hz": DRIVE_HZ,
                    "t_f1_s": i_f1 * DT_S,
                    "t_f2_s": i_f2 * DT_S,
                    "t_release_s": i_rel * DT_S,
                    "flags": "no_f2;late" if index == 2 else "",
                    "peak_force_n": 1.5,
                    "lateral_step_n": 0.2,
                    "p_yes": 0.9,
                    "seed": 1000 + index,
                }
            )
    pd.DataFrame(trial_rows).to_csv(directory / TRIALS_FILE, index=False)
    pd.concat(traces, ignore_index=True).to_parquet(directory / TRACES_FILE, index=False)
    meta = {"session": directory.name, "protocol_name": "demo", "seed": 7,
            "versions": {"psychoclick": "0.1.0"}, "status": "complete"}  # fmt: skip
    (directory / SESSION_FILE).write_text(json.dumps(meta))
    return directory


@pytest.fixture
def tables(session_dir: Path) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(trials, traces, session_meta) of `session_dir`, read as the replay reads them."""
    return (
        replay.read_trials(session_dir),
        pd.read_parquet(session_dir / TRACES_FILE),
        json.loads((session_dir / SESSION_FILE).read_text()),
    )


@pytest.fixture(autouse=True)
def strict_rerun() -> Iterator[None]:
    """Make rerun raise on data it cannot convert (by default it warns and drops it)."""
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


@pytest.fixture(autouse=True)
def no_viewer(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail any test that would start a native viewer."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a test tried to open a viewer")

    monkeypatch.setattr(replay, "spawn_viewer", refuse)
    monkeypatch.setattr(replay, "open_in_viewer", refuse)


# --------------------------------------------------------------------------- reading back


@dataclass(frozen=True)
class Rrd:
    """Record batches of an .rrd's recording store, by entity path."""

    batches: dict[str, list[pa.RecordBatch]]

    @classmethod
    def read(cls, path: Path) -> Rrd:
        reader = RrdReader(path)
        assert len(reader.recordings()) == 1
        batches: dict[str, list[pa.RecordBatch]] = defaultdict(list)
        for chunk in reader.stream().to_chunks():
            batches[chunk.entity_path].append(chunk.to_record_batch())
        return cls(batches)

    @property
    def paths(self) -> list[str]:
        """The entity paths that hold data."""
        return list(self.batches)

    def column(
        self, path: str, component: str, timeline: str = "trial_time"
    ) -> tuple[np.ndarray, list]:
        """(times in ns, values) of one temporal component of an entity, sorted by time."""
        parts = [
            b
            for b in self.batches[path]
            if component in b.schema.names and timeline in b.schema.names
        ]
        assert parts, f"no {component} on {timeline} at {path}"
        table = pa.Table.from_batches(parts).combine_chunks()
        times = table[timeline].cast(pa.int64()).to_numpy()
        order = np.argsort(times, kind="stable")
        values = table[component].to_pylist()
        return times[order], [values[k] for k in order]

    def scalars(self, path: str, timeline: str = "trial_time") -> tuple[np.ndarray, np.ndarray]:
        """(times in ns, (m, k) values) of an entity's Scalars."""
        times, values = self.column(path, "Scalars:scalars", timeline)
        return times, np.asarray(values, dtype=np.float64)


@pytest.fixture
def read_rrd() -> Callable[[Path], Rrd]:
    """`Rrd.read`: the record batches of a written .rrd, by entity path."""
    return Rrd.read
