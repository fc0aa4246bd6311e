"""A real session through the recording and the report (issues 5, 6, 7 together)."""

from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from psychoclick.session.runner import run_session
from psychoclick.viewer.recording import EVENTS, FORCE, RerunRecording
from psychoclick.viewer.slots import session_slots, trace_extents

PROTOCOL = """name: tiny
seed: 3
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 3, order: random}
reference:
  table: {C1: {median_pct: 100, std_pct: 8.49}}
"""


@pytest.fixture(scope="module")
def session(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("integ")
    f = tmp / "tiny.yaml"
    f.write_text(PROTOCOL)
    return run_session(f, out=tmp / "out", recording=RerunRecording(), progress=False).path


def test_recording_of_a_real_session_matches_its_tables(session):
    trials = pd.read_csv(session / "trials.csv", keep_default_na=False)
    traces = pd.read_parquet(session / "traces.parquet")
    reader = RrdReader(session / "recording.rrd")
    batches = defaultdict(list)
    for chunk in reader.stream().to_chunks():
        batches[chunk.entity_path].append(chunk.to_record_batch())
    parts = [b for b in batches[FORCE] if "Scalars:scalars" in b.schema.names]
    table = pa.Table.from_batches(parts).combine_chunks()
    t_ns = table["session_time"].cast(pa.int64()).to_numpy()
    values = np.array([v[0] for v in table["Scalars:scalars"].to_pylist()])
    slots = session_slots(trials, trace_extents(traces))
    events = [b for b in batches[EVENTS] if "TextLog:text" in b.schema.names]
    log = pa.Table.from_batches(events)
    for number, (_, row) in enumerate(trials.iterrows()):
        pid, ti = row.participant, int(row.trial_index)
        slot = slots[(pid, ti)]
        start = round(slot.offset_s * 1e9)
        mine = (t_ns >= start) & (t_ns < start + round(slot.duration_s * 1e9))
        assert mine.any(), f"no force for {pid} trial {ti}"
        tr = traces[(traces.participant == pid) & (traces.trial_index == ti)]
        lookup = dict(zip(np.round(tr.t_s.to_numpy() * 1e4).astype(int), tr.force_n.to_numpy(), strict=True))
        k = np.round((t_ns[mine] - start) / 1e5).astype(int)
        np.testing.assert_allclose(values[mine], [lookup[x] for x in k], rtol=0, atol=1e-6)
        text = " ".join(str(v) for v, n in zip(log["TextLog:text"].to_pylist(),
                                               log["trial"].to_pylist(), strict=True) if n == number)
        assert "f1" in text and row.response in text


def test_report_of_a_real_session(session):
    from analysis.cli import main

    assert main([str(session)]) == 0
    t1 = pd.read_csv(session / "report" / "table1.csv")
    trials = pd.read_csv(session / "trials.csv", keep_default_na=False)
    trials = trials[~trials.is_practice]
    rates = trials.groupby(["condition", "participant"]).correct.mean().mul(100).unstack(0)
    for _, r in t1.iterrows():
        assert r.median_pct == pytest.approx(rates[r.condition].median())
        assert r.std_pct == pytest.approx(rates[r.condition].std(ddof=1), nan_ok=True)
    html = (session / "report" / "report.html").read_text()
    # self-contained: figures embedded, nothing fetched from a network
    assert "data:image/svg+xml;base64," in html or "data:image/png;base64," in html
    for attr in ('src="http', "src='http", 'href="http', "url(http", "@import"):
        assert attr not in html


PARAMETRIC = """name: cs
seed: 4
participants: {count: 2}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  repetitions: 6
  order: fullRandom
  parametric: {condition: C1, parameter: u_b_m_s, levels: [0.02, 0.05, 0.1, 0.3]}
"""


def test_constant_stimuli_session_gets_one_psychometric_function_per_participant(tmp_path):
    from analysis.cli import main

    f = tmp_path / "cs.yaml"
    f.write_text(PARAMETRIC)
    s = run_session(f, out=tmp_path / "out", progress=False)
    trials = pd.read_csv(s.path / "trials.csv", keep_default_na=False)
    assert set(trials.condition) == {"C0", "C1@0.02", "C1@0.05", "C1@0.1", "C1@0.3"}
    assert main([str(s.path)]) == 0
    fits = pd.read_csv(s.path / "report" / "psychometric.csv")
    # levels C1@... share one function: pooled + both participants, over all 4 levels
    assert set(fits.condition) == {"C1"}
    assert set(fits.participant) == {"pooled", "P01", "P02"}
    assert (fits.n_levels == 4).all() and (fits[fits.participant == "pooled"].n_trials == 48).all()
