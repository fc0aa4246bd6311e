"""The session recording: written .rrd files read back with ``rerun.chunk.RrdReader``
(fixtures in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from psychoclick.session.format import SETPOINT_COLUMNS, VELOCITY_COLUMNS, VOLTAGE_COLUMNS
from psychoclick.viewer.decimation import RecordingOptions
from psychoclick.viewer.inputs import RecordingInputError
from psychoclick.viewer.recording import entity_path, write_recording

DT_S = 1e-4  # the 10 kHz of the session_dir fixture


def _sample_rows(times_ns: np.ndarray) -> np.ndarray:
    rows = np.round(times_ns / (DT_S * 1e9)).astype(np.int64)
    np.testing.assert_array_equal(rows * 100_000, times_ns)  # times are the 10 kHz grid
    return rows


def test_recording_matches_trials_and_traces(tables, read_rrd, tmp_path: Path) -> None:
    trials, traces, meta = tables
    out = write_recording(tmp_path / "session.rrd", trials, traces, session_meta=meta)
    assert out.stat().st_size > 0
    assert len(RrdReader(out).blueprints()) == 1
    rrd = read_rrd(out)

    offset_ns = 0
    for number, row in enumerate(trials.itertuples(index=False)):
        p, i = row.participant, row.trial_index
        trace = traces[(traces.participant == p) & (traces.trial_index == i)].reset_index()
        n = len(trace)

        # Force: logged samples are parquet samples, values unchanged, ending at the last one.
        times, force = rrd.scalars(entity_path("force", p, i, "measured"))
        rows = _sample_rows(times)
        assert rows[-1] == n - 1
        np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy()[rows])
        # ... and every sample of the 11 ms after f2 (a transient) is there.
        i_f2 = round(row.t_f2_s / DT_S)
        assert set(range(i_f2 - 10, i_f2 + 101)) <= set(rows.tolist())

        # Velocities: the four (d,q) columns, same samples.
        times_u, u = rrd.scalars(entity_path("velocity", p, i, "measured"))
        np.testing.assert_array_equal(times_u, times)
        np.testing.assert_array_equal(u, trace[list(VELOCITY_COLUMNS)].to_numpy()[rows])

        # Set-points: change points held until the next one reproduce every 10 kHz sample.
        times_r, ref = rrd.scalars(entity_path("velocity", p, i, "setpoint"))
        held = ref[np.searchsorted(_sample_rows(times_r), np.arange(n), side="right") - 1]
        np.testing.assert_array_equal(held, trace[list(SETPOINT_COLUMNS)].to_numpy())

        # f1 / f2 lines from trials.csv.
        _, thresholds = rrd.scalars(entity_path("force", p, i, "thresholds"))
        np.testing.assert_allclose(thresholds, [[row.f1_n, row.f2_n]] * 2)

        # session_time = offset + trial_time, offsets = cumulative trace durations.
        session_times, _ = rrd.scalars(entity_path("force", p, i, "measured"), "session_time")
        np.testing.assert_array_equal(session_times - times, offset_ns)
        offset_ns += n * 100_000

        # Events: start, f1, f2, release, answer, flags, on all three timelines.
        _, texts = rrd.column(entity_path("events", p, i), "TextLog:text")
        text = "\n".join(t[0] for t in texts)
        for needle in ("start", "f1 reached", "f2 reached", "release", f"answer: {row.response}"):
            assert needle in text, needle
        assert ("flags: no_f2, late" in text) == (row.flags == "no_f2;late")
        seq, _ = rrd.column(entity_path("events", p, i), "TextLog:text", "trial")
        assert set(seq.tolist()) == {number}

        # (d,q) arrows and particle path: decimated to 1 ms in the transients.
        times_a, arrows = rrd.column(entity_path("dq/velocity", p, i), "Arrows2D:vectors")
        rows_a = _sample_rows(times_a)
        assert len(rows_a) < n / 5
        uq = trace[["u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s"]].to_numpy()[rows_a]
        np.testing.assert_allclose(np.asarray(arrows)[:, :2].reshape(-1, 4), uq, rtol=1e-6)
        _, strips = rrd.column(entity_path("particle", p, i, "path"), "LineStrips2D:strips")
        assert len(strips) == len(rows_a)

    # The trials table: one row per trial, in trials.csv order, with its values.
    seq, conditions = rrd.column("/trials", "condition", "trial")
    np.testing.assert_array_equal(seq, np.arange(len(trials)))
    assert [c[0] for c in conditions] == trials["condition"].tolist()
    _, f2 = rrd.column("/trials", "f2_n", "trial")
    np.testing.assert_allclose([v[0] for v in f2], trials["f2_n"])


def test_full_rate_option_logs_every_sample(tables, read_rrd, tmp_path: Path) -> None:
    trials, traces, meta = tables
    out = write_recording(
        tmp_path / "full.rrd",
        trials,
        traces,
        session_meta=meta,
        options=RecordingOptions(base_period_s=0.0),
    )
    rrd = read_rrd(out)
    p, i = "P02", 2
    trace = traces[(traces.participant == p) & (traces.trial_index == i)]
    times, force = rrd.scalars(entity_path("force", p, i, "measured"))
    np.testing.assert_array_equal(_sample_rows(times), np.arange(len(trace)))
    np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy())
    _, v = rrd.scalars(entity_path("voltage", p, i))
    np.testing.assert_array_equal(v, trace[list(VOLTAGE_COLUMNS)].to_numpy())


def test_missing_trace_columns_are_named(tables, tmp_path: Path) -> None:
    trials, traces, meta = tables
    with pytest.raises(RecordingInputError, match="v_lq_v"):
        write_recording(
            tmp_path / "x.rrd", trials, traces.drop(columns="v_lq_v"), session_meta=meta
        )


def test_trials_without_traces_or_drive_frequency_warn(tables, read_rrd, tmp_path: Path) -> None:
    trials, traces, meta = tables
    trials.loc[1, "drive_frequency_hz"] = np.nan  # P01 trial 1
    traces = traces[~((traces.participant == "P02") & (traces.trial_index == 0))]
    rrd = read_rrd(write_recording(tmp_path / "w.rrd", trials, traces, session_meta=meta))

    _, texts = rrd.column(entity_path("events", "P02", 0), "TextLog:text")
    _, levels = rrd.column(entity_path("events", "P02", 0), "TextLog:level")
    assert ["P02 trial 0 (#3): no traces in traces.parquet"] in texts
    assert ["WARN"] in levels
    assert entity_path("force", "P02", 0, "measured") not in rrd.paths

    _, texts = rrd.column(entity_path("events", "P01", 1), "TextLog:text")
    assert ["P01 trial 1: no drive_frequency_hz, particle path not drawn"] in texts
    assert entity_path("particle", "P01", 1, "path") not in rrd.paths
    assert entity_path("dq/velocity", "P01", 1) in rrd.paths  # the phasors need no frequency


def test_phasors_are_cleared_when_their_trial_ends(tables, read_rrd, tmp_path: Path) -> None:
    """On session_time, latest-at would show a trial's last arrows during the next trials."""
    trials, traces, meta = tables
    rrd = read_rrd(write_recording(tmp_path / "c.rrd", trials, traces, session_meta=meta))
    offset_ns = 0
    for number, row in enumerate(trials.itertuples(index=False)):
        p, i = row.participant, row.trial_index
        offset_ns += int(((traces.participant == p) & (traces.trial_index == i)).sum()) * 100_000
        for root in ("dq/velocity", "dq/voltage", "particle"):
            path = entity_path(root, p, i)
            cleared = [b for b in rrd.batches[path] if "Clear:is_recursive" in b.schema.names]
            if number == len(trials) - 1:
                assert not cleared  # the last trial stays on screen
            else:
                times, _ = rrd.column(path, "Clear:is_recursive", "session_time")
                assert times.tolist() == [offset_ns]
