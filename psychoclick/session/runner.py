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

import contextlib
import hashlib
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from psychoclick.device.backend import CheckedBackend, DeviceBackend
from psychoclick.device.force import n_samples
from psychoclick.errors import DeviceError, SessionError
from psychoclick.experiment.protocol import ResolvedProtocol, load_protocol
from psychoclick.experiment.sequence import sequential
from psychoclick.experiment.study import Study, answer, participants, trial_draws
from psychoclick.participant.model import Participant
from psychoclick.physics.plate import save_plate
from psychoclick.record import chain
from psychoclick.record.chain import CHAIN_COLUMN
from psychoclick.record.files import SMALL_FILE_BYTES, Confined
from psychoclick.record.format import (
    FORMAT_VERSION,
    PLATE_FILE,
    PROTOCOL_FILE,
    SESSION_FILE,
    TRACE_PARTS_DIR,
)
from psychoclick.record.trials import read_trials, typed
from psychoclick.session.flow import present, run_sequential
from psychoclick.session.lifecycle import finalize, recompute_traces, start_live_recording
from psychoclick.session.lock import SessionLock
from psychoclick.session.meta import (
    read_meta,
    rewrite_meta_in_place,
    run_entry,
    seed_problem,
    write_meta,
)
from psychoclick.session.recording import Recording
from psychoclick.session.rows import success_table, summary_stats, trial_row
from psychoclick.session.screens import screen_settings
from psychoclick.session.store import (
    HEADER_LINE,
    Record,
    TrialWriter,
    csv_value,
    drop_torn_row,
    new_session_dir,
    parse_part_name,
    part_name,
    publish_session_dir,
    read_record,
    trace_table,
    utc_now,
    write_part,
)
from psychoclick.session.verify import verify

#: trials simulated per kernel call for the model responder (rows are still written one
#: by one, each flushed as it is answered)
CHUNK = 16
#: and at most this many samples per call (the presses' whole length at the device's rate,
#: one trial at least): a batch's arrays are most of a running session's memory, and 16 of
#: the longest presses a large population draws hold 1.7x the median batch's samples, so a
#: longer session would peak higher only because it drew a longer batch (issue 15)
BATCH_SAMPLES = 2**18
#: ``responder(person, draw, result, i, n)`` -> a Response, a bare answer or "undo"
#: (:mod:`psychoclick.session.responders`); it may have ``screens`` (psychoclick.session.flow)
Responder = Callable[[Participant, object, object, int, int], object]


@dataclass(frozen=True, kw_only=True)
class SessionSummary:
    path: Path
    status: str
    n_trials: int
    table: dict
    #: the practice trials among ``n_trials`` (None if the session did not complete); the
    #: table is computed on the other ``n_trials - n_practice``
    n_practice: int | None = None


def _record_protocol(source: ResolvedProtocol, seed: int, root: Confined) -> ResolvedProtocol:
    """Write the resolved protocol (and a copy of its plate) into the session and load it
    back: the session runs what its record says, and the record must say what the source
    meant (same trial specs, design and population), or nothing runs."""
    plate_file = None
    if source.model.device.plate:
        save_plate(source.plate, root.where(PLATE_FILE))
        plate_file = PLATE_FILE
    root.write_atomic(PROTOCOL_FILE, source.to_yaml(seed=seed, plate_file=plate_file))
    record = load_protocol(root.where(PROTOCOL_FILE))
    same = (dict(record.conditions) == dict(source.conditions) and record.design == source.design
            and record.population == source.population and record.plate == source.plate
            and record.finger == source.finger)
    if not same:
        raise SessionError(f"{root.where(PROTOCOL_FILE)}: the resolved protocol does not "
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


def responder_of(responder: Responder | None) -> str:
    """The record's name for who answers: the participant model, or a person."""
    return "model" if responder is None else "human"


def run_session(
    protocol_path: str | Path | ResolvedProtocol | None,
    *,
    out: str | Path = "sessions",
    seed: int | None = None,
    participant_ids: list[str] | None = None,
    responder: Responder | None = None,
    resume: str | Path | None = None,
    recording: Recording | None = None,
    progress: bool | None = None,
    on_trial: Callable[[int, int], None] | None = None,
    device_url: str | None = None,
) -> SessionSummary:
    """Run (or resume) a session. ``responder`` answers each press for a person (None: the
    participant model answers, and the record says so: session.json's and every row's
    ``responder`` is ``model``, else ``human``); it may return True/False, or "undo" to
    re-ask the previous trial, or raise KeyboardInterrupt to stop (the session is then
    aborted, and resumable). ``protocol_path`` may be a protocol already loaded (the CLI
    validates it first and runs that object). ``recording``: where the session's recording
    goes (:class:`~psychoclick.session.recording.Recording`; None: it has none).

    One writer at a time: the session directory is locked for as long as this runs
    (:class:`~psychoclick.session.lock.SessionLock`). A resume first checks that it resumes
    what it thinks: the record verifies (every kept row against the hash chain, the hashed
    files, session.json against protocol.yaml), and the PROTOCOL, ``seed``, participants
    and responder agree with it; its only repairs are the trials never recorded (a torn
    last row, a trial not yet run) and the derived files (traces from their parts or from
    the trials' seeds, the recording). A disk that fills, turns read-only or refuses a
    write mid-run is one SessionError line, the session aborted with every recorded trial
    kept."""
    opts = dict(responder=responder, recording=recording, progress=progress,
                on_trial=on_trial, device_url=device_url)
    if resume is not None:
        with Confined(resume) as root, SessionLock(root.path):
            resolved, meta, record = _check_resume(root, protocol_path, seed, participant_ids,
                                                   responder)
            return _guarded(root, meta, lambda: _run(root, resolved, meta, record, **opts))
    if protocol_path is None:
        raise SessionError("give a protocol file (or --resume SESSION_DIR)")
    source = protocol_path if isinstance(protocol_path, ResolvedProtocol) else load_protocol(protocol_path)
    seed = source.model.seed if seed is None else int(seed)
    if (why := seed_problem(seed)) is not None:
        raise SessionError(f"--seed {why}")
    ids = check_participants(participant_ids, source.participant_ids)
    url = device_url or source.device_url
    from psychoclick.device.urls import check_device_url

    check_device_url(url)  # a URL run cannot use is refused before a directory exists
    staging, final = new_session_dir(Path(out), source.name)
    # the lock is taken in the staging directory and held through its rename (flock holds
    # the file, whatever its path) until the session ends: no second writer in between
    lock = SessionLock(staging).__enter__()
    try:
        with Confined(staging) as root:
            resolved = _record_protocol(source, seed, root)
            started = utc_now()
            first = run_entry("start", started)
            meta = {"format_version": FORMAT_VERSION, "session": final.name,
                    "protocol_name": resolved.name, "protocol_file": str(source.path),
                    "source_sha256": source.sha256, "protocol_sha256": resolved.sha256,
                    "seed": seed, "versions": first["versions"], "platform": first["platform"],
                    "runs": [first], "started_utc": started, "ended_utc": None,
                    "status": "running", "responder": responder_of(responder),
                    "participant_ids": ids, "device": url or "simulated",
                    "trials_chain": {"rows": 0, "head_sha256": chain.genesis(HEADER_LINE).hex()}}
            write_meta(root, meta)
        session_dir = publish_session_dir(staging, final)
    except OSError as exc:
        lock.__exit__(None, None, None)
        shutil.rmtree(staging, ignore_errors=True)  # nothing was recorded yet
        raise SessionError(f"{final.parent}: cannot create the session ({_fault(exc)}); "
                           f"nothing was recorded") from None
    except BaseException:
        lock.__exit__(None, None, None)
        shutil.rmtree(staging, ignore_errors=True)
        raise
    try:
        with Confined(session_dir) as root:
            return _guarded(root, meta, lambda: _run(root, resolved, meta, None, **opts))
    finally:
        lock.__exit__(None, None, None)


def _fault(exc: OSError) -> str:
    """An I/O error as one clause: its reason and file."""
    where = f": {exc.filename}" if exc.filename else ""
    return f"{exc.strerror or exc}{where}"


def _guarded(root: Confined, meta: dict, run: Callable[[], SessionSummary]) -> SessionSummary:
    """``run()``, with every I/O fault (a full disk, a read-only or vanished file system, a
    refused permission, an I/O error) turned into one SessionError line, the session
    marked aborted with every recorded trial kept (a row is recorded once its fsync
    returned), and the command to resume it."""
    try:
        return run()
    except OSError as exc:
        state = ("session aborted with every recorded trial kept"
                 if _abort_after_fault(root, meta) else
                 "session.json could not be written either: the session reads as interrupted, "
                 "with every recorded trial kept")
        raise SessionError(f"{root.path}: {_fault(exc)}; {state}. When the disk is writable "
                           f"again, resume with: psychoclick run --resume {root.path}") from None


def _abort_after_fault(root: Confined, meta: dict) -> bool:
    """Mark the session aborted after an I/O fault: atomically if the directory still takes
    a new file, else by rewriting session.json in place (a full disk has its blocks, a
    directory made read-only still lets its files be written). False if neither can (a
    read-only file system): the session then reads as interrupted, which resumes the same."""
    meta["status"] = "aborted"
    meta["ended_utc"] = utc_now()
    try:
        write_meta(root, meta)
        return True
    except OSError:
        pass
    try:
        rewrite_meta_in_place(root, meta)
        return True
    except OSError:
        return False


def _check_resume(root: Confined, protocol_path, seed, participant_ids, responder
                  ) -> tuple[ResolvedProtocol, dict, Record]:
    """The record, session.json and trials of a session to resume, once they prove to be
    what the caller means to resume and unchanged since they were written (one SessionError
    line otherwise)."""
    session_dir = root.path
    meta = read_meta(root)
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise SessionError(f"{session_dir}: written by an older psychoclick (data format "
                           f"{version or '1 or 2'}; this one writes {FORMAT_VERSION}); it "
                           f"cannot be resumed")
    check = verify(session_dir, meta=meta)
    if check.damage:
        raise SessionError(f"{session_dir}: {check.damage[0]}; refusing to resume (psychoclick "
                           f"never re-hashes a changed record: restore it from a backup)")
    if protocol_path is not None:
        given = Path(protocol_path)
        sha = hashlib.sha256(given.read_bytes()).hexdigest() if given.is_file() else None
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
    who = responder_of(responder)
    if who != meta["responder"]:
        answered = {"model": "the participant model", "human": "a person"}
        raise SessionError(f"{session_dir}: its trials are answered by "
                           f"{answered[meta['responder']]} ({SESSION_FILE}: responder "
                           f"{meta['responder']}); its remaining trials cannot be answered by "
                           f"{answered[who]}")
    if meta["status"] == "complete" and check.ok:
        raise SessionError(f"{session_dir}: the session is already complete (and verifies)")
    if root.kind(PROTOCOL_FILE) != "a regular file" or (
            root.exists(PLATE_FILE) and root.kind(PLATE_FILE) != "a regular file"):
        raise SessionError(f"{session_dir}: {PROTOCOL_FILE} and {PLATE_FILE} must be regular "
                           f"files")
    root.read_bytes(PROTOCOL_FILE, max_bytes=SMALL_FILE_BYTES)  # bounded, no FIFO
    resolved = load_protocol(root.where(PROTOCOL_FILE))
    started = utc_now()
    meta.setdefault("resumed_utc", []).append(started)
    meta.setdefault("runs", []).append(run_entry("resume", started))
    if check.problems and any("torn" in p for p in check.problems):
        drop_torn_row(root)
    return resolved, meta, read_record(root)


def _run(root: Confined, resolved: ResolvedProtocol, meta: dict, record: Record | None, *,
         responder, recording, progress, on_trial, device_url) -> SessionSummary:
    from psychoclick.progress import progress_bar

    session_dir = root.path
    study = resolved.study(seed=meta["seed"])
    ids = check_participants(meta.get("participant_ids"), study.participant_ids)
    meta["participant_ids"] = ids
    # a resume may name the device anew (a port can change), else it runs on the session's
    url = device_url or (None if meta.get("device", "simulated") == "simulated" else meta["device"])
    meta["device"] = url or "simulated"
    device = _open_device(root, meta, resolved, url)
    people = participants(study, ids)
    # a plan known in advance (not adaptive, no invalid press to repeat): its trials, counted
    static = study.adaptive is None and study.design.max_repeats == 0
    plan = [(p, d) for p in people for d in trial_draws(study, p)] if static else []
    planned = len(plan) if static else None
    if record is not None and meta.get("n_trials_planned", planned) != planned:
        raise SessionError(f"{session_dir}: {SESSION_FILE} plans {meta['n_trials_planned']} "
                           f"trials, its protocol {planned}; refusing to resume")
    meta["n_trials_planned"] = planned
    done = record.done if record is not None else set()
    missing = verify(session_dir, meta=meta).missing_traces if record is not None else ()
    _drop_unrecorded_parts(root, done)
    if missing:
        if not device.reproducible:
            raise SessionError(f"{session_dir}: {len(missing)} recorded trial(s) have "
                               f"no traces, and {meta['device']} cannot recompute them (a real "
                               f"press): {list(missing[:10])}")
        recompute_traces(root, missing, _redo(study, device, people, root, meta))
    todo = [(p, d) for p, d in plan if (p.id, d.planned.trial_index) not in done]
    writer = TrialWriter(root, record)
    meta["status"] = "running"
    meta["trials_chain"] = writer.chain_record()
    write_meta(root, meta)
    # live recording only where no stored trial can be taken back or is stored already
    live = recording is not None and responder is None and not done and not missing
    if live:
        start_live_recording(root, meta, recording)
    run = _Run(study=study, device=device, writer=writer, root=root, session=meta["session"],
               responder=responder_of(responder), recording=recording if live else None)
    table: dict = {}
    n_practice = None
    # the model on a fixed yes/no plan runs in batches; everything else (a person, an
    # adaptive design, invalid presses repeated, two presses a trial) trial by trial
    batched = responder is None and static and not sequential(study)
    try:
        total = len(plan) if batched else len(people)
        label = f"{study.name}: {'trials' if batched else 'participants'}"
        # no live bar while a person answers: its redraw overwrites the prompt (issue 18)
        with progress_bar(label, total=total,
                          enabled=progress if responder is None else False) as advance:
            if batched:
                advance(len(plan) - len(todo))
                run.model(todo, advance, on_trial)
            else:
                recorded = (read_trials(root, as_text=True).to_dict("records")
                            if writer.rows else [])
                run_sequential(run, people, responder, recorded,
                               settings=screen_settings(resolved), advance=advance,
                               on_trial=on_trial, resumed=record is not None)
        trials = typed(finalize(root, meta, writer, recording=recording, live=live))
        live = False  # finalize closed it
        table = summary_stats(success_table(trials))
        n_practice = int(trials["is_practice"].sum())
    except KeyboardInterrupt:
        _abort(root, meta, writer)
    except DeviceError as exc:
        # the trial in flight is not recorded (its row is written after its traces, both
        # after the trial ended); every finished trial is kept, and --resume re-runs it
        _abort(root, meta, writer)
        raise type(exc)(f"{exc}; session aborted with every finished trial kept. Resume "
                        f"with: psychoclick run --resume {session_dir}") from None
    finally:
        writer.close()
        device.close()
        if live:  # stopped early: the partial recording is not the session's
            recording.cancel()
    return SessionSummary(path=session_dir, status=meta["status"],
                          n_trials=len(plan) or writer.rows, table=table,
                          n_practice=n_practice)


def _open_device(root: Confined, meta: dict, resolved: ResolvedProtocol, url: str | None
                 ) -> CheckedBackend:
    """The session's device, reset with its seed, every answer of it checked against the
    contract (:class:`~psychoclick.device.backend.CheckedBackend`); a device that cannot be
    opened, or a backend that is not a DeviceBackend, aborts the session in one line."""
    device = None
    try:
        device = CheckedBackend(resolved.device(url))
        device.reset(seed=meta["seed"])
        return device
    except DeviceError as exc:
        if device is not None:
            with contextlib.suppress(DeviceError):
                device.close()
        meta["status"] = "aborted"
        meta["ended_utc"] = utc_now()
        write_meta(root, meta)
        raise type(exc)(f"{exc}; session aborted with every finished trial kept. Resume "
                        f"with: psychoclick run --resume {root.path}") from None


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


def _abort(root: Confined, meta: dict, writer: TrialWriter) -> None:
    meta["status"] = "aborted"
    meta["ended_utc"] = utc_now()
    meta["trials_chain"] = writer.chain_record()
    write_meta(root, meta)


def _drop_unrecorded_parts(root: Confined, done: set[tuple[str, int]]) -> None:
    """Trace parts of a trial in flight when the session stopped (no row): not recorded.
    ``traces/`` must be a real directory: a link there is refused, never emptied."""
    with root.subdir(TRACE_PARTS_DIR, create=True) as parts:
        for name in parts.names():
            if parse_part_name(name) not in done:
                parts.unlink(name)


def _redo(study, device, people, root: Confined, meta: dict):
    """``redo(pid, trial_index)`` -> (result, row): the trial recomputed from its seed, its
    presses as its row says it presented them (:func:`draw_from_row`)."""
    from psychoclick.experiment.sequence import draw_from_row

    by_id = {p.id: p for p in people}
    rows = read_trials(root, as_text=True)
    recorded = {(r["participant"], int(r["trial_index"])): r for r in rows.to_dict("records")}

    def redo(pid: str, index: int):
        person, row = by_id[pid], recorded[(pid, index)]
        draw = draw_from_row(study, person, row)
        result = present(device, draw)
        reply, p = answer(person, draw, result)
        level = float(row["stimulus_level"]) if row["procedure"] else None
        return result, trial_row(study, person, draw, result, reply, p, meta["session"],
                                 responder=meta["responder"], level=level,
                                 procedure=row["procedure"])

    return redo


@dataclass(frozen=True, kw_only=True)
class _Run:
    """What every trial of a running session is recorded with."""

    study: Study
    device: DeviceBackend
    writer: TrialWriter
    root: Confined
    #: session.json's name and responder, which every row states
    session: str
    responder: str
    #: fed each stored trial while the session runs (None: recorded later, or not at all)
    recording: Recording | None = None

    def _remove_part(self, pid: str, trial_index: int) -> None:
        with self.root.subdir(TRACE_PARTS_DIR) as parts:
            parts.unlink(part_name(pid, trial_index), missing_ok=True)

    def record(self, person, draw, result, yes, p, **extra) -> dict[str, str]:
        """Traces first, then the row: a row in trials.csv always has its traces; then
        the recording's rows, from what was stored. Returns the row as trials.csv holds it
        (text)."""
        traces = trace_table(result, person.id, draw.planned.trial_index)
        with self.root.subdir(TRACE_PARTS_DIR, create=True) as parts:
            write_part(parts, traces, person.id, draw.planned.trial_index)
        row = trial_row(self.study, person, draw, result, yes, p, self.session,
                        responder=self.responder, wall_time_utc=utc_now(), **extra)
        row[CHAIN_COLUMN] = self.writer.write(row)
        text = {k: str(csv_value(v)) for k, v in row.items()}
        if self.recording is not None:
            self.recording.add(text, traces)
        return text

    def model(self, todo, advance, on_trial) -> None:
        # as many trials per call as the device computes together (the simulation: 16,
        # for speed); a device of max_batch 1 runs and records one trial at a time, so a
        # failure loses at most the trial in flight
        lengths = [n_samples(d.press, self.device.sample_period_s) for _, d in todo]
        spans = batches(lengths, max_trials=min(CHUNK, self.device.max_batch),
                        max_samples=BATCH_SAMPLES)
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
