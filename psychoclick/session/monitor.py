"""Watching a session as it is written: what ``psychoclick monitor`` shows the experimenter.

:class:`SessionWatch` reads the session's files each time it is asked (session.json and
trials.csv, confined and bounded like every reader of a session: :mod:`psychoclick.record.
files`; protocol.yaml once, for each participant's plan), never writes and takes no lock,
so it cannot disturb the run it watches. :func:`monitor_text` is the view, a pure function
of what was read.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping, Sequence
from pathlib import Path

from psychoclick.errors import SessionError
from psychoclick.record.files import TRIALS_FILE_BYTES, Confined
from psychoclick.record.format import PROTOCOL_FILE, TRIALS_FILE
from psychoclick.session.screens import Progress, progress_of, success_line

#: how many of the current participant's last trials the view lists
LAST_TRIALS = 5


def _utc(text: str) -> dt.datetime | None:
    try:
        return dt.datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=dt.UTC)
    except (TypeError, ValueError):
        return None


def _ago(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s ago"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min ago"
    return f"{seconds / 3600:.1f} h ago"


def monitor_text(meta: Mapping, rows: Sequence[Mapping[str, str]],
                 planned: Mapping[str, int | None], *, task: str = "yes_no",
                 now: dt.datetime | None = None) -> str:
    """The experimenter's view of a session: ``meta`` its session.json, ``rows`` the rows of
    trials.csv recorded so far (text), ``planned`` each participant's planned trials (None:
    an adaptive design's). ``now`` (UTC) dates the last answer (None: not dated)."""
    ids = list(meta.get("participant_ids") or planned)
    by_id: dict[str, list] = {p: [] for p in ids}
    for r in rows:
        by_id.setdefault(r.get("participant", ""), []).append(r)
    people: list[Progress] = []
    for p in ids:
        done = by_id[p]
        base = planned.get(p)
        repeats = sum(r.get("repeat_of", "") != "" for r in done)
        people.append(progress_of(p, done, None if base is None else base + repeats))
    n_planned = {pl for pl in planned.values()}
    each = (f"{n_planned.pop()} trials each" if len(n_planned) == 1 and None not in n_planned
            else "adaptive")
    lines = [f"psychoclick monitor - {meta.get('session', '?')}",
             f"protocol {meta.get('protocol_name', '?')} ({'2IFC' if task == '2ifc' else 'yes/no'}, "
             f"{len(ids)} participant(s), {each}); answered by "
             f"{'a person' if meta.get('responder') == 'human' else 'the participant model'}; "
             f"status {meta.get('status', '?')}"]
    last = rows[-1] if rows else None
    if last is None:
        lines.append(f"now: waiting for {ids[0] if ids else '?'}'s first trial")
    else:
        current = next(x for x in people if x.participant == last.get("participant"))
        when = ""
        stamp = _utc(last.get("wall_time_utc", ""))
        if now is not None and stamp is not None:
            when = f", last answer {_ago(max(0.0, (now - stamp).total_seconds()))}"
        if current.complete:
            following = [x for x in people if not x.complete and x.done == 0]
            lines.append(f"now: {current.participant} done ({current.counter()})"
                         + (f"; next: {following[0].participant} (hand-over)" if following
                            else "") + when)
        else:
            phase = "practice" if last.get("is_practice") == "True" else "main"
            block = last.get("block_name") or ""
            where = f", block {block}" if block and phase == "main" else ""
            total = f"/{current.planned}" if current.planned is not None else ""
            lines.append(f"now: {current.participant}, trial {current.done}{total} recorded "
                         f"({phase}{where}){when}")
    lines.append("")
    lines.append(f"{'participant':<11} {'trials':<10} {'practice':>8} {'invalid':>7} "
                 f"{'mean rt':>8}  success (valid main trials)")
    for x in people:
        total = f"{x.done}/{x.planned}" if x.planned is not None else f"{x.done}"
        total += " done" if x.complete else ""
        rt = f"{x.mean_rt_s:.2f} s" if x.mean_rt_s is not None else "-"
        lines.append(f"{x.participant:<11} {total:<10} {x.practice:>8} {x.invalid:>7} {rt:>8}  "
                     f"{success_line(x) if x.done else '-'}")
    if last is not None:
        mine = by_id[last.get("participant", "")][-LAST_TRIALS:]
        lines += ["", f"last trials of {last.get('participant')}:"]
        for r in mine:
            bits = [f"#{int(r['trial_index']) + 1:<4}", f"{r.get('condition', ''):<10}",
                    f"answer {r.get('response', ''):<3}",
                    "correct" if r.get("correct") == "True" else "wrong  "]
            if r.get("rt_s"):
                bits.append(f"rt {float(r['rt_s']):.2f} s")
            if r.get("confidence"):
                bits.append(f"confidence {r['confidence']}")
            if r.get("valid") == "False":
                bits.append(f"INVALID ({r.get('flags') or 'rule'})")
            if r.get("repeat_of"):
                bits.append(f"repeats #{int(r['repeat_of']) + 1}")
            if r.get("is_practice") == "True":
                bits.append("practice")
            lines.append("  " + "  ".join(bits))
    return "\n".join(lines)


class SessionWatch:
    """A session directory watched read-only: :meth:`view` reads its files anew."""

    def __init__(self, session_dir: str | Path):
        from psychoclick.experiment.protocol import load_protocol
        from psychoclick.session.meta import read_meta

        self.path = Path(session_dir)
        with Confined(self.path) as root:
            self.meta = read_meta(root)
            root.read_bytes(PROTOCOL_FILE, max_bytes=1 << 20)  # a regular file, bounded
        resolved = load_protocol(self.path / PROTOCOL_FILE)
        self.task = resolved.model.response.task
        n = None if resolved.adaptive is not None else resolved.design.n_trials()
        self.planned = {p: n for p in self.meta.get("participant_ids") or resolved.participant_ids}
        self.complete = False
        self.n_rows = 0

    def rows(self) -> list[dict[str, str]]:
        """trials.csv's recorded rows (a torn last line, being written, left out)."""
        from psychoclick.record.trials import parse_trials

        with Confined(self.path) as root:
            if not root.exists(TRIALS_FILE):
                return []
            data = root.read_bytes(TRIALS_FILE, max_bytes=TRIALS_FILE_BYTES)
        data = data[: data.rfind(b"\n") + 1]
        if data.count(b"\n") < 2:
            return []
        try:
            return parse_trials(data, as_text=True).to_dict("records")
        except SessionError:
            return []

    def view(self) -> str:
        from psychoclick.session.meta import read_meta

        with Confined(self.path) as root:
            self.meta = read_meta(root)
        rows = self.rows()
        self.n_rows = len(rows)
        self.complete = self.meta.get("status") == "complete"
        return monitor_text(self.meta, rows, self.planned, task=self.task,
                            now=dt.datetime.now(dt.UTC))
