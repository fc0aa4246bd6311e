"""Running a session: the only place that owns files and time.

``<out>/<protocol-name>-<UTC timestamp>/`` holds (docs/data-format.md,
:mod:`psychoclick.record.format`): ``protocol.yaml`` (the resolved protocol: what the
session runs, enough to resume or repeat it anywhere), ``session.json``, ``trials.csv``, the
per-trial trace parts merged into ``traces.parquet`` at the end, and ``recording.rrd``.

A session streams: at most one batch of trials (:data:`CHUNK` trials, :data:`BATCH_SAMPLES`
samples) is in flight between the device and the files, and each trial's traces, row and
recording rows leave memory once they are stored, so its memory does not grow with its
length. The recording is logged as the trials are stored
(:class:`~psychoclick.viewer.recording.SessionRecorder`), when the model answers and the
session starts afresh; a resumed or interactive session (where an undo takes
a stored trial back) is recorded from its files when it completes, one trial at a time.

The protocol is loaded once from the source file, written resolved to ``protocol.yaml``,
and the session then runs what it loads from that record (checked equal to the source's
trial specs); ``--resume`` reads only the record. Crash safety (:mod:`psychoclick.session.
store`): a session killed at any moment keeps every trial whose row reached ``trials.csv``;
``--resume`` drops a torn last line and any trace without a row and runs the remaining
trials, so the final ``trials.csv`` equals an uninterrupted run's (but for ``wall_``
columns). A session directory is never overwritten. Ctrl-C marks it aborted, keeps its data.
"""

from __future__ import annotations

import platform
import shutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from psychoclick.device.backend import DeviceBackend, TrialResult
from psychoclick.device.force import n_samples
from psychoclick.errors import DeviceError, SessionError
from psychoclick.experiment.protocol import ResolvedProtocol, load_protocol
from psychoclick.experiment.study import Study, TrialDraw, answer, participants, trial_draws
from psychoclick.participant.model import Participant
from psychoclick.physics.plate import save_plate
from psychoclick.record.format import (
    PLATE_FILE,
    PROTOCOL_FILE,
    SESSION_FILE,
    TRACE_PARTS_DIR,
    TRIALS_FILE,
)
from psychoclick.session.lifecycle import (
    finalize,
    open_live_recording,
    recompute_traces,
    write_meta,
)
from psychoclick.session.lock import SessionLock
from psychoclick.session.responders import Response, as_response
from psychoclick.session.rows import success_table, summary_stats, trial_row
from psychoclick.session.store import (
    TrialWriter,
    csv_value,
    inside,
    new_session_dir,
    parse_part_name,
    part_name,
    publish_session_dir,
    read_done,
    rows_count,
    trace_table,
    utc_now,
    write_part_atomic,
)
from psychoclick.session.verify import read_meta, sha256_file, verify

if TYPE_CHECKING:
    from psychoclick.viewer.recording import SessionRecorder

#: trials simulated per kernel call for the model responder (rows are still written one
#: by one, each flushed as it is answered)
CHUNK = 16
#: and at most this many samples per call (the presses' whole length at the device's rate,
#: one trial at least): a batch's arrays are most of a running session's memory, and 16 of
#: the longest presses a large population draws hold 1.7x the median batch's samples, so a
#: longer session would peak higher only because it drew a longer batch (issue 15)
BATCH_SAMPLES = 2**18

Responder = Callable[[Participant, TrialDraw, TrialResult, int, int], Response | bool | str]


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
    #: the practice trials among ``n_trials`` (None if the session did not complete); the
    #: table is computed on the other ``n_trials - n_practice``
    n_practice: int | None = None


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


def check_participants(ids: Sequence[str] | None, known: Sequence[str]) -> list[str]:
    """The participants a session runs: ``ids`` (each once, each one of ``known``), or all."""
    if not ids:
        return list(known)
    ids = [str(p) for p in ids]
    twice = sorted({p for p in ids if ids.count(p) > 1})
    if twice:
        raise SessionError(f"--participants: {', '.join(twice)} given more than once")
    unknown = [p for p in ids if p not in known]
    if unknown:
        raise SessionError(f"--participants: unknown participant(s) {', '.join(unknown)[:200]}; "
                           f"the protocol has {known[0]}..{known[-1]}")
    return ids


def run_session(
    protocol_path: str | Path | ResolvedProtocol | None,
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
    device_url: str | None = None,
) -> SessionSummary:
    """Run (or resume) a session. ``responder`` answers each press (None: the participant
    model); it may return True/False, or "undo" to re-ask the previous trial, or raise
    KeyboardInterrupt to stop (the session is then aborted, and resumable). ``protocol_path``
    may be a protocol already loaded (the CLI validates it first and runs that object).

    One writer at a time: the session directory is locked for as long as this runs
    (:class:`~psychoclick.session.lock.SessionLock`). A resume first checks that it resumes
    what it thinks: the record's sha256, and the PROTOCOL, ``seed`` and participants if
    given; it then repairs what can be repaired (a torn row, unmerged or missing traces, a
    missing recording)."""
    opts = dict(responder=responder, rerun=rerun, progress=progress, on_trial=on_trial,
                device_url=device_url)
    if resume is not None:
        session_dir = Path(resume)
        if not session_dir.is_dir():
            raise SessionError(f"{session_dir}: not a session directory")
        with SessionLock(session_dir):
            resolved, meta = _check_resume(session_dir, protocol_path, seed, participant_ids)
            return _run(session_dir, resolved, meta, **opts)
    if protocol_path is None:
        raise SessionError("give a protocol file (or --resume SESSION_DIR)")
    source = protocol_path if isinstance(protocol_path, ResolvedProtocol) else load_protocol(protocol_path)
    seed = source.model.seed if seed is None else int(seed)
    if not 0 <= seed < 2**63:
        raise SessionError(f"--seed must be in [0, 2^63) (got {seed})")
    ids = check_participants(participant_ids, source.participant_ids)
    staging, final = new_session_dir(Path(out), source.name)
    with SessionLock(staging):
        try:
            resolved = _record_protocol(source, seed, staging)
            meta = {"session": final.name, "protocol_name": resolved.name,
                    "protocol_file": str(source.path), "source_sha256": source.sha256,
                    "protocol_sha256": resolved.sha256, "seed": seed,
                    "versions": _versions(), "platform": platform.platform(),
                    "started_utc": utc_now(), "ended_utc": None, "status": "running",
                    "responder": responder_name, "participant_ids": ids,
                    "device": device_url or resolved.device_url or "simulated"}
            write_meta(staging, meta)
            session_dir = publish_session_dir(staging, final)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)  # nothing was recorded yet
            raise
        return _run(session_dir, resolved, meta, **opts)


def _check_resume(session_dir: Path, protocol_path, seed, participant_ids
                  ) -> tuple[ResolvedProtocol, dict]:
    """The record and session.json of a session to resume, once they prove to be what the
    caller means to resume (one SessionError line otherwise)."""
    meta = read_meta(session_dir)
    record = session_dir / PROTOCOL_FILE
    if not record.is_file():
        raise SessionError(f"{session_dir}: no {PROTOCOL_FILE}; nothing to resume")
    if sha256_file(record) != meta["protocol_sha256"]:
        raise SessionError(f"{record}: changed since the session started (its sha256 differs from "
                           f"{SESSION_FILE}); refusing to resume into a different protocol")
    if protocol_path is not None:
        given = Path(protocol_path)
        sha = sha256_file(given) if given.is_file() else None
        if sha not in (meta.get("source_sha256"), meta["protocol_sha256"]):
            raise SessionError(f"{given}: not the protocol this session was started with "
                               f"({meta.get('protocol_file', PROTOCOL_FILE)}); omit PROTOCOL to "
                               f"resume from its record")
    if seed is not None and int(seed) != meta["seed"]:
        raise SessionError(f"--seed {seed}: this session runs with seed {meta['seed']}; omit "
                           f"--seed to resume it")
    stored = meta.get("participant_ids")
    if participant_ids and list(participant_ids) != stored:
        raise SessionError(f"--participants: this session runs {stored}; omit --participants "
                           f"to resume it")
    if meta["status"] == "complete" and verify(session_dir).ok:
        raise SessionError(f"{session_dir}: the session is already complete (and verifies)")
    resolved = load_protocol(record)
    meta.setdefault("resumed_utc", []).append(utc_now())
    return resolved, meta


def _run(session_dir: Path, resolved: ResolvedProtocol, meta: dict, *, responder, rerun,
         progress, on_trial, device_url) -> SessionSummary:
    from psychoclick.progress import progress_bar

    study = resolved.study(seed=meta["seed"])
    ids = check_participants(meta.get("participant_ids"), study.participant_ids)
    meta["participant_ids"] = ids
    # a resume may name the device anew (a port can change), else it runs on the session's
    url = device_url or (None if meta.get("device", "simulated") == "simulated" else meta["device"])
    device = resolved.device(url)
    meta["device"] = url or "simulated"
    device.reset(seed=meta["seed"])
    people = participants(study, ids)
    plan = [] if study.adaptive else [(p, d) for p in people for d in trial_draws(study, p)]
    meta["n_trials_planned"] = len(plan) if not study.adaptive else None
    meta["status"] = "running"
    write_meta(session_dir, meta)

    columns, done = read_done(session_dir)
    check = verify(session_dir, meta=meta)
    if any("duplicate" in p or "header" in p for p in check.problems):
        raise SessionError(f"{session_dir}: cannot resume: {'; '.join(check.problems)}")
    _drop_unrecorded_parts(session_dir, done)
    if check.missing_traces:
        if not getattr(device, "reproducible", False):
            raise SessionError(f"{session_dir}: {len(check.missing_traces)} recorded trial(s) have "
                               f"no traces, and {meta['device']} cannot recompute them (a real "
                               f"press): {list(check.missing_traces[:10])}")
        recompute_traces(session_dir, check.missing_traces, _redo(study, device, people, session_dir))
    todo = [(p, d) for p, d in plan if (p.id, d.planned.trial_index) not in done]
    writer = TrialWriter(session_dir / TRIALS_FILE, columns)
    # live recording only where no stored trial can be taken back or is stored already
    live = rerun and responder is None and not done and not check.missing_traces
    recorder = open_live_recording(session_dir, meta) if live else None
    run = _Run(study=study, device=device, writer=writer, session_dir=session_dir,
               recorder=recorder)
    table: dict = {}
    n_practice = None
    try:
        total = len(plan) if plan else len(people)
        label = f"{study.name}: {'trials' if plan else 'participants (adaptive)'}"
        # no live bar while a person answers: its redraw overwrites the prompt (issue 18);
        # the responder prints its progress between trials (psychoclick.session.responders)
        with progress_bar(label, total=total,
                          enabled=progress if responder is None else False) as advance:
            advance(len(plan) - len(todo))
            if study.adaptive:
                run.adaptive(people, responder, advance, on_trial)
            elif responder is None:
                run.model(todo, advance, on_trial)
            else:
                run.interactive(todo, responder, advance)
        writer.close()
        trials = finalize(session_dir, meta, rerun=rerun, recorder=recorder)
        recorder = None  # finalize closed it
        typed = _typed(trials)
        table = summary_stats(success_table(typed))
        n_practice = int(typed["is_practice"].astype(bool).sum())
    except KeyboardInterrupt:
        _abort(session_dir, meta)
    except DeviceError as exc:
        # the trial in flight is not recorded (its row is written after its traces, both
        # after the trial ended); every finished trial is kept, and --resume re-runs it
        _abort(session_dir, meta)
        raise DeviceError(f"{exc}; session aborted with every finished trial kept. Resume "
                          f"with: psychoclick run --resume {session_dir}") from None
    finally:
        writer.close()
        device.close()
        if recorder is not None:  # stopped early: the partial recording is not the session's
            recorder.rec.disconnect()
    return SessionSummary(path=session_dir, status=meta["status"],
                          n_trials=len(plan) or rows_count(session_dir / TRIALS_FILE), table=table,
                          n_practice=n_practice)


def batches(lengths: Sequence[int], *, max_trials: int, max_samples: int) -> list[range]:
    """Consecutive spans of the trials whose lengths (in samples) are ``lengths``, in order:
    each of at most ``max_trials`` trials and ``max_samples`` samples, but never empty (a
    trial longer than ``max_samples`` is a batch of its own). Results do not depend on it:
    the simulation of a trial does not depend on the batch it runs in."""
    spans: list[range] = []
    start, total = 0, 0
    for i, n in enumerate(lengths):
        if i > start and (i - start >= max_trials or total + n > max_samples):
            spans.append(range(start, i))
            start, total = i, 0
        total += n
    if start < len(lengths):
        spans.append(range(start, len(lengths)))
    return spans


def _abort(session_dir: Path, meta: dict) -> None:
    meta["status"] = "aborted"
    meta["ended_utc"] = utc_now()
    write_meta(session_dir, meta)


def _drop_unrecorded_parts(session_dir: Path, done: set[tuple[str, int]]) -> None:
    """Trace parts of a trial in flight when the session stopped (no row): not recorded."""
    part_dir = session_dir / TRACE_PARTS_DIR
    part_dir.mkdir(exist_ok=True)
    for part in part_dir.iterdir():
        if parse_part_name(part.name) not in done:
            part.unlink()


def _redo(study, device, people, session_dir: Path):
    """``redo(pid, trial_index)`` -> (result, row): the trial recomputed from its seed."""
    from psychoclick.device.trial_spec import apply_level
    from psychoclick.experiment.adaptive_trials import draw_trial

    by_id = {p.id: p for p in people}
    rows = pd.read_csv(session_dir / TRIALS_FILE, keep_default_na=False, dtype=str)
    recorded = {(r["participant"], int(r["trial_index"])): r for r in rows.to_dict("records")}

    def redo(pid: str, index: int):
        person, row = by_id[pid], recorded[(pid, index)]
        level = float(row["stimulus_level"]) if row["stimulus_level"] else None
        if study.adaptive is None:
            draw = next(d for d in trial_draws(study, person) if d.planned.trial_index == index)
        else:
            spec = study.conditions[row["condition"]]
            if row["procedure"]:
                spec = apply_level(spec, study.adaptive.parameter, level)
            draw = draw_trial(study, person, study.participant_index(pid), index, row["condition"],
                              spec, int(row["block"]), row["is_practice"] == "True")
        result = device.run_trial(draw.spec, draw.press, seed=draw.device_seed)
        yes, p = answer(person, draw, result)
        extra = {"level": level, "procedure": row["procedure"]} if study.adaptive else {}
        return result, trial_row(study, person, draw, result, yes, p, session_dir.name, **extra)

    return redo


def _typed(trials: pd.DataFrame) -> pd.DataFrame:
    t = trials.copy()
    for c in ("is_practice", "correct", "is_catch"):
        t[c] = t[c].astype(str).str.lower() == "true"
    return t


@dataclass(frozen=True, kw_only=True)
class _Run:
    """What every trial of a running session is recorded with."""

    study: Study
    device: DeviceBackend
    writer: TrialWriter
    session_dir: Path
    recorder: SessionRecorder | None = None

    def _part(self, pid: str, trial_index: int) -> Path:
        return inside(self.session_dir, self.session_dir / TRACE_PARTS_DIR / part_name(pid, trial_index))

    def record(self, person, draw, result, yes, p, **extra) -> None:
        """Traces first, then the row: a row in trials.csv always has its traces; then
        the recording's rows, from what was stored (the row as trials.csv holds it)."""
        traces = trace_table(result, person.id, draw.planned.trial_index)
        write_part_atomic(traces, self._part(person.id, draw.planned.trial_index))
        row = trial_row(self.study, person, draw, result, yes, p, self.session_dir.name,
                        wall_time_utc=utc_now(), **extra)
        self.writer.write(row)
        if self.recorder is not None:
            from psychoclick.viewer.recording import trace_columns

            self.recorder.add({k: str(csv_value(v)) for k, v in row.items()},
                              trace_columns(traces))

    def model(self, todo, advance, on_trial) -> None:
        from psychoclick.device.simulated import SimulatedDevice

        # the simulation computes trials in batches (speed); any other device runs and
        # records one trial at a time, so a failure loses at most the trial in flight
        if isinstance(self.device, SimulatedDevice):
            lengths = [n_samples(d.press, self.device.sample_period_s) for _, d in todo]
            spans = batches(lengths, max_trials=CHUNK, max_samples=BATCH_SAMPLES)
        else:
            spans = [range(i, i + 1) for i in range(len(todo))]
        for span in spans:
            start, chunk = span.start, todo[span.start:span.stop]
            results = self.device.run_batch([d.spec for _, d in chunk], [d.press for _, d in chunk],
                                            [d.device_seed for _, d in chunk])
            for k, (person, draw) in enumerate(chunk):
                # each result leaves memory once stored, and the batch before the next one
                # runs: one batch in flight, whatever the session's length
                result, results[k] = results[k], None
                yes, p = answer(person, draw, result)
                self.record(person, draw, result, yes, p)
                del result
                advance(1)
                if on_trial:
                    on_trial(start + k, len(todo))
            del results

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
            answered = as_response(reply)
            self.record(person, draw, result, answered.answer, None, response_key=answered.key,
                        rt_s=answered.rt_s)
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
                    answered = Response(answer=yes)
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
                    answered = as_response(reply)
                    yes, p = answered.answer, None
                self.record(person, draw, result, yes, p, level=trial.level, procedure=trial.procedure,
                            response_key=answered.key, rt_s=answered.rt_s)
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
