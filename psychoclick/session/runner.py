"""Running a session: the only place that owns files and time.

``<out>/<protocol-name>-<UTC timestamp>/`` holds (docs/data-format.md):

* ``protocol.yaml``: the resolved protocol (every default filled in, the population and the
  plate inlined, the seed used), enough to resume or repeat the session anywhere;
* ``session.json``: seed, protocol sha256, package versions, platform, start and end times,
  status ``running`` / ``complete`` / ``aborted``; rewritten atomically (temp file + rename);
* ``trials.csv``: one row per trial, appended, flushed and fsync'ed as each trial ends;
* ``traces/``: one Parquet file per trial (written to a temp name, then renamed) while the
  session runs, merged into ``traces.parquet`` when it completes;
* ``recording.rrd``: the rerun recording, written at the end unless ``--no-rerun``.

Crash safety: a session killed at any moment (kill -9 included) keeps every trial whose row
reached ``trials.csv``; ``--resume`` drops a torn last line and any trace without a row,
rebuilds the same Study from ``protocol.yaml`` and runs the remaining trials, so the final
``trials.csv`` equals an uninterrupted run's (but for ``wall_`` columns). A session
directory is never overwritten. Ctrl-C marks the session aborted and keeps its data.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import os
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from psychoclick.device.simulated import SimulatedDevice, TrialResult
from psychoclick.errors import SessionError
from psychoclick.experiment.protocol import (
    LoadedProtocol,
    device_for,
    load_protocol,
    resolved_yaml,
    to_study,
)
from psychoclick.experiment.study import (
    TrialDraw,
    answer,
    participants,
    success_table,
    summary_stats,
    trial_draws,
    trial_row,
)
from psychoclick.participant.model import Participant
from psychoclick.physics.loop import COMPONENTS
from psychoclick.physics.plate import save_plate

TRIALS = "trials.csv"
SESSION = "session.json"
PROTOCOL = "protocol.yaml"
TRACE_DIR = "traces"
TRACES = "traces.parquet"
#: traces are stored from this long before f1 to this long after the release
TRACE_BEFORE_S = 0.02
TRACE_AFTER_S = 0.05
#: trials simulated per kernel call for the model responder (rows are still written one
#: by one, each flushed as it is answered)
CHUNK = 16

Responder = Callable[[Participant, TrialDraw, TrialResult, int, int], "bool | str"]


def utc_now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in ("psychoclick", "numpy", "scipy", "pandas", "numba", "rerun-sdk", "pydantic",
                "statsmodels", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


@dataclass(frozen=True, kw_only=True)
class SessionSummary:
    path: Path
    status: str
    n_trials: int
    table: dict


class TrialWriter:
    """Appends rows to trials.csv, each flushed and fsync'ed (crash safety)."""

    def __init__(self, path: Path, columns: list[str] | None):
        self.path = path
        self.columns = columns
        self._fh = open(path, "a", newline="")  # noqa: SIM115 - closed in close()

    def write(self, row: dict) -> None:
        if self.columns is None:
            self.columns = list(row)
            self._emit(self.columns)
        self._emit([_csv_value(row.get(c, "")) for c in self.columns])

    def _emit(self, values: list) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def drop_last(self) -> None:
        """Remove the last row (undo), rewriting the file atomically."""
        self._fh.close()
        lines = self.path.read_text().splitlines(keepends=True)
        _write_atomic(self.path, "".join(lines[:-1]))
        self._fh = open(self.path, "a", newline="")  # noqa: SIM115

    def close(self) -> None:
        self._fh.close()


def _csv_value(v):
    if isinstance(v, bool | np.bool_):
        return "True" if v else "False"
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return v


TRACE_FLOATS = ["force_n", "ref_bd_m_s", "ref_bq_m_s", "ref_ld_m_s", "ref_lq_m_s", "u_bd_m_s",
                "u_bq_m_s", "u_ld_m_s", "u_lq_m_s", "v_bd_v", "v_bq_v", "v_ld_v", "v_lq_v",
                "friction_coefficient", "lateral_force_n"]


def trace_table(result: TrialResult, participant: str, trial_index: int) -> pa.Table:
    """The stored window of a trial's traces, from 20 ms before f1 to 50 ms after the
    release, as float32 (7 significant digits, far beyond what the sensors resolve)."""
    ev = result.events
    n = result.force_n.size
    period = result.sample_period_s
    k0 = 0 if ev.t_f1_s is None else max(int(round((ev.t_f1_s - TRACE_BEFORE_S) / period)), 0)
    k1 = n if ev.t_release_s is None else min(int(round((ev.t_release_s + TRACE_AFTER_S) / period)) + 1, n)
    sl = slice(k0, k1)
    cols = {
        "force_n": result.force_n[sl],
        **{f"ref_{c}_m_s": result.setpoints_m_s[sl, j] for j, c in enumerate(COMPONENTS)},
        **{f"u_{c}_m_s": result.u_m_s[sl, j] for j, c in enumerate(COMPONENTS)},
        **{f"v_{c}_v": result.v_v[sl, j] for j, c in enumerate(COMPONENTS)},
        "friction_coefficient": result.friction_coefficient[sl],
        "lateral_force_n": result.lateral_force_n[sl],
    }
    m = k1 - k0
    arrays = [pa.DictionaryArray.from_arrays(pa.array(np.zeros(m, dtype=np.int32)),
                                             pa.array([participant])),
              pa.array(np.full(m, trial_index, dtype=np.int32)),
              pa.array((np.arange(k0, k1) * period).astype(np.float32)),
              pa.array(result.state[sl].astype(np.int8))]
    arrays += [pa.array(cols[c].astype(np.float32)) for c in TRACE_FLOATS]
    names = ["participant", "trial_index", "t_s", "state", *TRACE_FLOATS]
    return pa.Table.from_arrays(arrays, names=names)


def _write_part_atomic(table: pa.Table, path: Path) -> None:
    """Per-trial parts are Arrow IPC files, uncompressed: quick to write while the session
    runs; :func:`merge_traces` compresses them once at the end."""
    import pyarrow.feather as feather

    tmp = path.with_name(path.name + ".tmp")
    feather.write_feather(table, tmp, compression="uncompressed")
    os.replace(tmp, path)


def _part_name(pid: str, trial_index: int) -> str:
    return f"{pid}_{trial_index:05d}.arrow"


def merge_traces(session_dir: Path) -> Path | None:
    """traces/*.arrow -> traces.parquet (zstd, byte-stream-split floats: ~2x smaller)."""
    import pyarrow.feather as feather

    parts = sorted((session_dir / TRACE_DIR).glob("*.arrow"))
    if not parts:
        return None
    table = pa.concat_tables([feather.read_table(p) for p in parts]).unify_dictionaries()
    table = table.set_column(0, "participant", table["participant"].cast(pa.string()))
    out = session_dir / TRACES
    tmp = out.with_name(out.name + ".tmp")
    floats = ["t_s", *TRACE_FLOATS]
    pq.write_table(table, tmp, compression="zstd", use_dictionary=["participant"],
                   use_byte_stream_split=floats)
    os.replace(tmp, out)
    for p in parts:
        p.unlink()
    (session_dir / TRACE_DIR).rmdir()
    return out


def _new_session_dir(out: Path, name: str) -> Path:
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    out.mkdir(parents=True, exist_ok=True)
    for k in range(1000):
        path = out / (f"{name}-{stamp}" if k == 0 else f"{name}-{stamp}-{k}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
    raise SessionError(f"{out}: cannot create a new session directory for {name!r}")


def _resolved_protocol(loaded: LoadedProtocol, seed: int, session_dir: Path) -> str:
    """The resolved YAML with the population inlined and the plate copied next to it."""
    data = yaml.safe_load(resolved_yaml(loaded, seed=seed))
    study = to_study(loaded, seed=seed)
    data["participants"]["population"] = study.population.to_dict()
    if loaded.model.device.plate:
        device = device_for(loaded)
        save_plate(device.plate, session_dir / "plate.yaml")
        data["device"]["plate"] = "plate.yaml"
    header = resolved_yaml(loaded, seed=seed).splitlines()[0]
    return header + "\n" + yaml.safe_dump(data, sort_keys=False)


def _read_done(session_dir: Path) -> tuple[list[str] | None, set[tuple[str, int]]]:
    """Columns and completed (participant, trial_index) of trials.csv, dropping a torn line."""
    path = session_dir / TRIALS
    if not path.exists():
        return None, set()
    text = path.read_text()
    if text and not text.endswith("\n"):
        # the process died while writing the last row: it was not recorded
        text = text[: text.rfind("\n") + 1]
        _write_atomic(path, text)
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return None, set()
    header = rows[0]
    ip, it = header.index("participant"), header.index("trial_index")
    return header, {(r[ip], int(r[it])) for r in rows[1:] if len(r) == len(header)}


def run_session(
    protocol_path: str | Path | None,
    *,
    out: str | Path = "sessions",
    seed: int | None = None,
    participant_ids: list[str] | None = None,
    responder: Responder | None = None,
    responder_name: str = "model",
    resume: str | Path | None = None,
    rerun: bool = True,
    progress: bool | None = None,
    on_trial: Callable[[int, int], None] | None = None,
) -> SessionSummary:
    """Run (or resume) a session. ``responder`` answers each press (None: the participant
    model); it may return True/False, or "undo" to re-ask the previous trial, or raise
    KeyboardInterrupt to stop (the session is then aborted, and resumable)."""
    from psychoclick.progress import progress_bar

    if resume is not None:
        session_dir = Path(resume)
        meta_path = session_dir / SESSION
        if not meta_path.exists() or not (session_dir / PROTOCOL).exists():
            raise SessionError(f"{session_dir}: not a session directory (no {SESSION} / {PROTOCOL})")
        meta = json.loads(meta_path.read_text())
        if meta.get("status") == "complete":
            raise SessionError(f"{session_dir}: the session is already complete")
        loaded = load_protocol(session_dir / PROTOCOL)
        seed = int(meta["seed"])
        participant_ids = meta.get("participant_ids")
        responder_name = meta.get("responder", responder_name)
        meta.setdefault("resumed_utc", []).append(utc_now())
    else:
        if protocol_path is None:
            raise SessionError("give a protocol file (or --resume SESSION_DIR)")
        loaded = load_protocol(protocol_path)
        seed = loaded.model.seed if seed is None else int(seed)
        session_dir = _new_session_dir(Path(out), loaded.model.name)
        (session_dir / PROTOCOL).write_text(_resolved_protocol(loaded, seed, session_dir))
        loaded = load_protocol(session_dir / PROTOCOL)
        meta = {"session": session_dir.name, "protocol_name": loaded.model.name,
                "protocol_file": str(protocol_path), "protocol_sha256": loaded.sha256, "seed": seed,
                "versions": _versions(), "platform": platform.platform(),
                "started_utc": utc_now(), "ended_utc": None, "status": "running",
                "responder": responder_name, "participant_ids": participant_ids}
    study = to_study(loaded, seed=seed, participant_ids=participant_ids)
    ids = participant_ids or list(study.participant_ids)
    meta["participant_ids"] = ids
    device = device_for(loaded)
    device.reset(seed=seed)
    people = participants(study, ids)
    plan = [] if study.adaptive else [(p, d) for p in people for d in trial_draws(study, p)]
    meta["n_trials_planned"] = len(plan) if not study.adaptive else None
    meta["status"] = "running"
    _write_atomic(session_dir / SESSION, json.dumps(meta, indent=2) + "\n")

    columns, done = _read_done(session_dir)
    trace_dir = session_dir / TRACE_DIR
    trace_dir.mkdir(exist_ok=True)
    for part in trace_dir.glob("*"):
        name = part.name.split(".")[0]
        pid, _, idx = name.rpartition("_")
        if part.suffix == ".tmp" or (pid, int(idx or -1)) not in done:
            part.unlink()  # a trial in flight when the session stopped
    todo = [(p, d) for p, d in plan if (p.id, d.planned.trial_index) not in done]
    writer = TrialWriter(session_dir / TRIALS, columns)
    status = "aborted"
    try:
        total = len(plan) if plan else len(people)
        label = f"{study.name}: {'trials' if plan else 'participants (adaptive)'}"
        with progress_bar(label, total=total, enabled=progress) as advance:
            advance(len(plan) - len(todo))
            if study.adaptive:
                _run_adaptive(people, device, study, writer, session_dir, responder, advance, on_trial)
            elif responder is None:
                _run_model(todo, device, study, writer, session_dir, advance, on_trial)
            else:
                _run_interactive(todo, device, study, writer, session_dir, responder, advance)
        status = "complete"
    except KeyboardInterrupt:
        status = "aborted"
    finally:
        writer.close()
        meta["status"] = status if status == "complete" else "aborted"
        meta["ended_utc"] = utc_now()
        _write_atomic(session_dir / SESSION, json.dumps(meta, indent=2) + "\n")
    table = {}
    n_done = _rows_count(session_dir / TRIALS)
    if status == "complete":
        merge_traces(session_dir)
        trials = pd.read_csv(session_dir / TRIALS, keep_default_na=False)
        table = summary_stats(success_table(_typed(trials)))
        if rerun:
            write_session_recording(session_dir, trials, meta)
    return SessionSummary(path=session_dir, status=meta["status"], n_trials=len(plan) or n_done,
                          table=table)


def _rows_count(path: Path) -> int:
    return max(len(path.read_text().splitlines()) - 1, 0) if path.exists() else 0


def _typed(trials: pd.DataFrame) -> pd.DataFrame:
    t = trials.copy()
    for c in ("is_practice", "correct", "is_catch"):
        t[c] = t[c].astype(str).str.lower() == "true"
    return t


def write_session_recording(session_dir: Path, trials: pd.DataFrame, meta: dict) -> Path:
    from psychoclick.viewer.recording import write_recording

    traces = pd.read_parquet(session_dir / TRACES)
    return write_recording(session_dir / "recording.rrd", trials, traces, session_meta=meta)


def _record(study, person, draw, result, yes, p, writer, session_dir, **extra) -> None:
    """Traces first, then the row: a row in trials.csv always has its traces."""
    _write_part_atomic(trace_table(result, person.id, draw.planned.trial_index),
                       session_dir / TRACE_DIR / _part_name(person.id, draw.planned.trial_index))
    row = trial_row(study, person, draw, result, yes, p, session_dir.name, **extra)
    row["wall_time_utc"] = utc_now()
    writer.write(row)


def _run_model(todo, device: SimulatedDevice, study, writer, session_dir, advance, on_trial) -> None:
    for start in range(0, len(todo), CHUNK):
        chunk = todo[start:start + CHUNK]
        results = device.run_batch([d.spec for _, d in chunk], [d.press for _, d in chunk],
                                   [d.device_seed for _, d in chunk])
        for k, ((person, draw), result) in enumerate(zip(chunk, results, strict=True)):
            yes, p = answer(person, draw, result)
            _record(study, person, draw, result, yes, p, writer, session_dir)
            advance(1)
            if on_trial:
                on_trial(start + k, len(todo))


def _run_interactive(todo, device, study, writer, session_dir, responder, advance) -> None:
    i = 0
    history: list[tuple] = []
    while i < len(todo):
        person, draw = todo[i]
        result = device.run_trial(draw.spec, draw.press, seed=draw.device_seed)
        reply = responder(person, draw, result, i, len(todo))
        if reply == "undo":
            if not history:
                continue
            writer.drop_last()
            last_person, last_draw = history.pop()
            part = session_dir / TRACE_DIR / _part_name(last_person.id, last_draw.planned.trial_index)
            part.unlink(missing_ok=True)
            i -= 1
            advance(-1)
            continue
        _record(study, person, draw, result, bool(reply), None, writer, session_dir)
        history.append((person, draw))
        advance(1)
        i += 1


def _done_rows(session_dir: Path, pid: str) -> list[dict]:
    path = session_dir / TRIALS
    if not path.exists() or _rows_count(path) == 0:
        return []
    df = pd.read_csv(path, keep_default_na=False, dtype=str)
    return df[df["participant"] == pid].to_dict("records")


def _run_adaptive(people, device, study, writer, session_dir, responder, advance, on_trial) -> None:
    """Trial by trial: the next level depends on the answers (psychoclick.experiment.adaptive_trials)."""
    from psychoclick.experiment.adaptive_trials import trials as adaptive_trials

    count = 0
    for person in people:
        done = _done_rows(session_dir, person.id)
        gen = adaptive_trials(study.adaptive, study, person, done)
        try:
            trial, _ = next(gen)
        except StopIteration:
            advance(1)
            continue
        while True:
            draw = trial.draw
            result = device.run_trial(draw.spec, draw.press, seed=draw.device_seed)
            if responder is None:
                yes, p = answer(person, draw, result)
            else:
                reply = responder(person, draw, result, len(done), 0)
                if reply == "undo":
                    if done:
                        writer.drop_last()
                        last = done.pop()
                        (session_dir / TRACE_DIR / _part_name(person.id, int(last["trial_index"]))
                         ).unlink(missing_ok=True)
                    gen = adaptive_trials(study.adaptive, study, person, done)
                    trial, _ = next(gen)
                    continue
                yes, p = bool(reply), None
            _record(study, person, draw, result, yes, p, writer, session_dir,
                    level=trial.level, procedure=trial.procedure)
            done.append({"procedure": trial.procedure, "stimulus_level": trial.level,
                         "response": "yes" if yes else "no", "trial_index": draw.planned.trial_index})
            count += 1
            if on_trial:
                on_trial(count, 0)
            try:
                trial, _ = gen.send(yes)
            except StopIteration:
                break
        advance(1)
