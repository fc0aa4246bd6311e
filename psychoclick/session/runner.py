"""Running a session: the only place that owns files and time.

``<out>/<protocol-name>-<UTC timestamp>/`` holds (docs/data-format.md,
:mod:`psychoclick.session.format`): ``protocol.yaml`` (the resolved protocol: what the
session runs, enough to resume or repeat it anywhere), ``session.json``, ``trials.csv``, the
per-trial trace parts merged into ``traces.parquet`` at the end, and ``recording.rrd``.

The protocol is loaded once from the source file, written resolved to ``protocol.yaml``,
and the session then runs what it loads from that record (checked equal to the source's
trial specs); ``--resume`` reads only the record. Crash safety (:mod:`psychoclick.session.
store`): a session killed at any moment keeps every trial whose row reached ``trials.csv``;
``--resume`` drops a torn last line and any trace without a row and runs the remaining
trials, so the final ``trials.csv`` equals an uninterrupted run's (but for ``wall_``
columns). A session directory is never overwritten. Ctrl-C marks it aborted, keeps its data.
"""

from __future__ import annotations

import json
import platform
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pandas as pd

from psychoclick.device.simulated import SimulatedDevice, TrialResult
from psychoclick.errors import SessionError
from psychoclick.experiment.protocol import ResolvedProtocol, load_protocol
from psychoclick.experiment.study import Study, TrialDraw, answer, participants, trial_draws
from psychoclick.participant.model import Participant
from psychoclick.physics.plate import save_plate
from psychoclick.session.format import (
    PLATE_FILE,
    PROTOCOL_FILE,
    RECORDING_FILE,
    SESSION_FILE,
    TRACE_PARTS_DIR,
    TRACES_FILE,
    TRIALS_FILE,
)
from psychoclick.session.rows import success_table, summary_stats, trial_row
from psychoclick.session.store import (
    TrialWriter,
    merge_traces,
    new_session_dir,
    part_name,
    read_done,
    rows_count,
    trace_table,
    utc_now,
    write_atomic,
    write_part_atomic,
)

#: trials simulated per kernel call for the model responder (rows are still written one
#: by one, each flushed as it is answered)
CHUNK = 16

Responder = Callable[[Participant, TrialDraw, TrialResult, int, int], "bool | str"]


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for pkg in ("psychoclick", "numpy", "scipy", "pandas", "numba", "rerun-sdk", "pydantic",
                "statsmodels", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclass(frozen=True, kw_only=True)
class SessionSummary:
    path: Path
    status: str
    n_trials: int
    table: dict


def _record_protocol(source: ResolvedProtocol, seed: int, session_dir: Path) -> ResolvedProtocol:
    """Write the resolved protocol (and a copy of its plate) into the session and load it
    back: the session runs what its record says, and the record must say what the source
    meant (same trial specs, design and population), or nothing runs."""
    plate_file = None
    if source.model.device.plate:
        save_plate(source.plate, session_dir / PLATE_FILE)
        plate_file = PLATE_FILE
    (session_dir / PROTOCOL_FILE).write_text(source.to_yaml(seed=seed, plate_file=plate_file))
    record = load_protocol(session_dir / PROTOCOL_FILE)
    same = (dict(record.conditions) == dict(source.conditions) and record.design == source.design
            and record.population == source.population and record.plate == source.plate
            and record.finger == source.finger)
    if not same:
        raise SessionError(f"{session_dir / PROTOCOL_FILE}: the resolved protocol does not "
                           f"reproduce {source.path} (a psychoclick bug; please report it)")
    return record


def _check_participants(ids: list[str] | None, known: tuple[str, ...]) -> list[str]:
    if not ids:
        return list(known)
    unknown = [p for p in ids if p not in known]
    if unknown:
        raise SessionError(f"unknown participant(s) {unknown}; the protocol has {known[0]}..{known[-1]}")
    return list(ids)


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
        meta_path = session_dir / SESSION_FILE
        if not meta_path.exists() or not (session_dir / PROTOCOL_FILE).exists():
            raise SessionError(f"{session_dir}: not a session directory (no {SESSION_FILE} / "
                               f"{PROTOCOL_FILE})")
        meta = json.loads(meta_path.read_text())
        if meta.get("status") == "complete":
            raise SessionError(f"{session_dir}: the session is already complete")
        resolved = load_protocol(session_dir / PROTOCOL_FILE)
        seed = int(meta["seed"])
        participant_ids = meta.get("participant_ids")
        responder_name = meta.get("responder", responder_name)
        meta.setdefault("resumed_utc", []).append(utc_now())
    else:
        if protocol_path is None:
            raise SessionError("give a protocol file (or --resume SESSION_DIR)")
        source = load_protocol(protocol_path)
        seed = source.model.seed if seed is None else int(seed)
        participant_ids = _check_participants(participant_ids, source.participant_ids)
        session_dir = new_session_dir(Path(out), source.name)
        resolved = _record_protocol(source, seed, session_dir)
        meta = {"session": session_dir.name, "protocol_name": resolved.name,
                "protocol_file": str(protocol_path), "protocol_sha256": resolved.sha256, "seed": seed,
                "versions": _versions(), "platform": platform.platform(),
                "started_utc": utc_now(), "ended_utc": None, "status": "running",
                "responder": responder_name, "participant_ids": participant_ids}
    study = resolved.study(seed=seed)
    ids = _check_participants(participant_ids, study.participant_ids)
    meta["participant_ids"] = ids
    device = resolved.device()
    device.reset(seed=seed)
    people = participants(study, ids)
    plan = [] if study.adaptive else [(p, d) for p in people for d in trial_draws(study, p)]
    meta["n_trials_planned"] = len(plan) if not study.adaptive else None
    meta["status"] = "running"
    write_atomic(session_dir / SESSION_FILE, json.dumps(meta, indent=2) + "\n")

    columns, done = read_done(session_dir)
    trace_dir = session_dir / TRACE_PARTS_DIR
    trace_dir.mkdir(exist_ok=True)
    for part in trace_dir.glob("*"):
        name = part.name.split(".")[0]
        pid, _, idx = name.rpartition("_")
        if part.suffix == ".tmp" or (pid, int(idx or -1)) not in done:
            part.unlink()  # a trial in flight when the session stopped
    todo = [(p, d) for p, d in plan if (p.id, d.planned.trial_index) not in done]
    writer = TrialWriter(session_dir / TRIALS_FILE, columns)
    status = "aborted"
    run = _Run(study=study, device=device, writer=writer, session_dir=session_dir)
    try:
        total = len(plan) if plan else len(people)
        label = f"{study.name}: {'trials' if plan else 'participants (adaptive)'}"
        with progress_bar(label, total=total, enabled=progress) as advance:
            advance(len(plan) - len(todo))
            if study.adaptive:
                run.adaptive(people, responder, advance, on_trial)
            elif responder is None:
                run.model(todo, advance, on_trial)
            else:
                run.interactive(todo, responder, advance)
        status = "complete"
    except KeyboardInterrupt:
        status = "aborted"
    finally:
        writer.close()
        meta["status"] = status if status == "complete" else "aborted"
        meta["ended_utc"] = utc_now()
        write_atomic(session_dir / SESSION_FILE, json.dumps(meta, indent=2) + "\n")
    table = {}
    n_done = rows_count(session_dir / TRIALS_FILE)
    if status == "complete":
        merge_traces(session_dir)
        trials = pd.read_csv(session_dir / TRIALS_FILE, keep_default_na=False)
        table = summary_stats(success_table(_typed(trials)))
        if rerun:
            write_session_recording(session_dir, trials, meta)
    return SessionSummary(path=session_dir, status=meta["status"], n_trials=len(plan) or n_done,
                          table=table)


def _typed(trials: pd.DataFrame) -> pd.DataFrame:
    t = trials.copy()
    for c in ("is_practice", "correct", "is_catch"):
        t[c] = t[c].astype(str).str.lower() == "true"
    return t


def write_session_recording(session_dir: Path, trials: pd.DataFrame, meta: dict) -> Path:
    from psychoclick.viewer.recording import write_recording

    traces = pd.read_parquet(session_dir / TRACES_FILE)
    return write_recording(session_dir / RECORDING_FILE, trials, traces, session_meta=meta)


@dataclass(frozen=True, kw_only=True)
class _Run:
    """What every trial of a running session is recorded with."""

    study: Study
    device: SimulatedDevice
    writer: TrialWriter
    session_dir: Path

    def _part(self, pid: str, trial_index: int) -> Path:
        return self.session_dir / TRACE_PARTS_DIR / part_name(pid, trial_index)

    def record(self, person, draw, result, yes, p, **extra) -> None:
        """Traces first, then the row: a row in trials.csv always has its traces."""
        write_part_atomic(trace_table(result, person.id, draw.planned.trial_index),
                          self._part(person.id, draw.planned.trial_index))
        self.writer.write(trial_row(self.study, person, draw, result, yes, p,
                                    self.session_dir.name, wall_time_utc=utc_now(), **extra))

    def model(self, todo, advance, on_trial) -> None:
        for start in range(0, len(todo), CHUNK):
            chunk = todo[start:start + CHUNK]
            results = self.device.run_batch([d.spec for _, d in chunk], [d.press for _, d in chunk],
                                            [d.device_seed for _, d in chunk])
            for k, ((person, draw), result) in enumerate(zip(chunk, results, strict=True)):
                yes, p = answer(person, draw, result)
                self.record(person, draw, result, yes, p)
                advance(1)
                if on_trial:
                    on_trial(start + k, len(todo))

    def interactive(self, todo, responder, advance) -> None:
        i = 0
        history: list[tuple] = []
        while i < len(todo):
            person, draw = todo[i]
            result = self.device.run_trial(draw.spec, draw.press, seed=draw.device_seed)
            reply = responder(person, draw, result, i, len(todo))
            if reply == "undo":
                if not history:
                    continue
                self.writer.drop_last()
                last_person, last_draw = history.pop()
                self._part(last_person.id, last_draw.planned.trial_index).unlink(missing_ok=True)
                i -= 1
                advance(-1)
                continue
            self.record(person, draw, result, bool(reply), None)
            history.append((person, draw))
            advance(1)
            i += 1

    def _done_rows(self, pid: str) -> list[dict]:
        path = self.session_dir / TRIALS_FILE
        if not path.exists() or rows_count(path) == 0:
            return []
        df = pd.read_csv(path, keep_default_na=False, dtype=str)
        return df[df["participant"] == pid].to_dict("records")

    def adaptive(self, people, responder, advance, on_trial) -> None:
        """Trial by trial: the next level depends on the answers
        (:mod:`psychoclick.experiment.adaptive_trials`)."""
        from psychoclick.experiment.adaptive_trials import trials as adaptive_trials

        study, count = self.study, 0
        for person in people:
            done = self._done_rows(person.id)
            gen = adaptive_trials(study.adaptive, study, person, done)
            try:
                trial, _ = next(gen)
            except StopIteration:
                advance(1)
                continue
            while True:
                draw = trial.draw
                result = self.device.run_trial(draw.spec, draw.press, seed=draw.device_seed)
                if responder is None:
                    yes, p = answer(person, draw, result)
                else:
                    reply = responder(person, draw, result, len(done), 0)
                    if reply == "undo":
                        if done:
                            self.writer.drop_last()
                            last = done.pop()
                            self._part(person.id, int(last["trial_index"])).unlink(missing_ok=True)
                        gen = adaptive_trials(study.adaptive, study, person, done)
                        trial, _ = next(gen)
                        continue
                    yes, p = bool(reply), None
                self.record(person, draw, result, yes, p, level=trial.level, procedure=trial.procedure)
                done.append({"procedure": trial.procedure, "stimulus_level": trial.level,
                             "response": "yes" if yes else "no",
                             "trial_index": draw.planned.trial_index})
                count += 1
                if on_trial:
                    on_trial(count, 0)
                try:
                    trial, _ = gen.send(yes)
                except StopIteration:
                    break
            advance(1)
