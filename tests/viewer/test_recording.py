"""The session recording: written .rrd files read back with ``rerun.chunk.RrdReader``
(fixtures in conftest.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from psychoclick.record.format import SETPOINT_COLUMNS, VELOCITY_COLUMNS, VOLTAGE_COLUMNS
from psychoclick.viewer import recording as R
from psychoclick.viewer.decimation import RecordingOptions
from psychoclick.viewer.inputs import RecordingInputError
from psychoclick.viewer.recording import write_recording
from psychoclick.viewer.slots import session_slots, trace_extents

DT_S = 1e-4  # the 10 kHz of the session_dir fixture


def _sample_rows(times_ns: np.ndarray) -> np.ndarray:
    rows = np.round(times_ns / (DT_S * 1e9)).astype(np.int64)
    np.testing.assert_array_equal(rows * 100_000, times_ns)  # times are the 10 kHz grid
    return rows


def _of_trial(rrd, path: str, slot, component: str = "Scalars:scalars"):
    """(times in ns from the trial's start, values) of one trial's rows of an entity: those
    in its slot on session_time."""
    times, values = rrd.column(path, component, "session_time")
    start = round(slot.offset_s * 1e9)
    end = round((slot.offset_s + slot.duration_s) * 1e9)
    inside = (times >= start) & (times < end)
    return times[inside] - start, [v for v, keep in zip(values, inside, strict=True) if keep]


def _scalars(rrd, path: str, slot):
    times, values = _of_trial(rrd, path, slot)
    return times, np.asarray(values, dtype=np.float64)


def test_one_entity_per_quantity(tables, read_rrd, tmp_path: Path) -> None:
    """The trials share one entity per quantity (a few dozen paths, whatever the length)."""
    trials, traces, meta = tables
    rrd = read_rrd(write_recording(tmp_path / "s.rrd", trials, traces, session_meta=meta))
    data = {R.EVENTS, R.FORCE, R.THRESHOLDS, R.VELOCITY, R.SETPOINT, R.VOLTAGE,
            R.LATERAL_FORCE, R.FRICTION, R.DQ_VELOCITY, R.DQ_VOLTAGE, R.PARTICLE_PATH,
            R.PARTICLE_START, "/trials", "/session"}
    assert data <= set(rrd.paths)
    assert len(rrd.paths) < 30
    assert not [p for p in rrd.paths if "trial_" in p or "P01" in p]
    # One chunk per entity for these 6 trials (fewer than TRIALS_PER_CHUNK), besides statics.
    temporal = [b for b in rrd.batches[R.FORCE] if "session_time" in b.schema.names]
    assert len(temporal) == 1
    # The dense traces are on session_time only: all trials in one entity would draw one
    # line on trial_time.
    assert "trial_time" not in temporal[0].schema.names


def test_recording_matches_trials_and_traces(tables, read_rrd, tmp_path: Path) -> None:
    trials, traces, meta = tables
    out = write_recording(tmp_path / "session.rrd", trials, traces, session_meta=meta)
    assert out.stat().st_size > 0
    assert len(RrdReader(out).blueprints()) == 1
    rrd = read_rrd(out)
    slots = session_slots(trials, trace_extents(traces))

    offset_ns = 0
    for number, row in enumerate(trials.itertuples(index=False)):
        p, i = row.participant, row.trial_index
        slot = slots[(p, i)]
        trace = traces[(traces.participant == p) & (traces.trial_index == i)].reset_index()
        n = len(trace)
        # session_time: trials end to end, offsets = cumulative trace durations.
        assert round(slot.offset_s * 1e9) == offset_ns
        offset_ns += n * 100_000

        # Force: logged samples are parquet samples, values unchanged, ending at the last one.
        times, force = _scalars(rrd, R.FORCE, slot)
        rows = _sample_rows(times)
        assert rows[-1] == n - 1
        np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy()[rows])
        # ... and every sample of the 11 ms after f2 (a transient) is there.
        i_f2 = round(row.t_f2_s / DT_S)
        assert set(range(i_f2 - 10, i_f2 + 101)) <= set(rows.tolist())

        # Velocities: the four (d,q) columns, same samples.
        times_u, u = _scalars(rrd, R.VELOCITY, slot)
        np.testing.assert_array_equal(times_u, times)
        np.testing.assert_array_equal(u, trace[list(VELOCITY_COLUMNS)].to_numpy()[rows])

        # Set-points: change points held until the next one reproduce every 10 kHz sample.
        times_r, ref = _scalars(rrd, R.SETPOINT, slot)
        held = ref[np.searchsorted(_sample_rows(times_r), np.arange(n), side="right") - 1]
        np.testing.assert_array_equal(held, trace[list(SETPOINT_COLUMNS)].to_numpy())

        # f1 / f2 lines from trials.csv.
        _, thresholds = _scalars(rrd, R.THRESHOLDS, slot)
        np.testing.assert_allclose(thresholds, [[row.f1_n, row.f2_n]] * 2)

        # Events: start, f1, f2, release, answer, flags, on all three timelines.
        # (the answer and the flags come at the trial's end, where the next trial starts)
        seq, all_texts = rrd.column(R.EVENTS, "TextLog:text", "trial")
        texts = [t[0] for s, t in zip(seq, all_texts, strict=True) if s == number]
        text = "\n".join(texts)
        for needle in ("start", "f1 reached", "f2 reached", "release", f"answer: {row.response}"):
            assert needle in text, needle
        assert ("flags: no_f2, late" in text) == (row.flags == "no_f2;late")
        at, during = _of_trial(rrd, R.EVENTS, slot, "TextLog:text")
        assert at[0] == 0 and texts[0] in {t[0] for t in during}  # its start, at its slot

        # (d,q) arrows and particle path: decimated to 1 ms in the transients.
        times_a, arrows = _of_trial(rrd, R.DQ_VELOCITY, slot, "Arrows2D:vectors")
        rows_a = _sample_rows(times_a)
        assert len(rows_a) < n / 5
        uq = trace[["u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s"]].to_numpy()[rows_a]
        np.testing.assert_allclose(np.asarray(arrows)[:, :2].reshape(-1, 4), uq, rtol=1e-6)
        _, strips = _of_trial(rrd, R.PARTICLE_PATH, slot, "LineStrips2D:strips")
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
    slot = session_slots(trials, trace_extents(traces))[(p, i)]
    trace = traces[(traces.participant == p) & (traces.trial_index == i)]
    times, force = _scalars(rrd, R.FORCE, slot)
    np.testing.assert_array_equal(_sample_rows(times), np.arange(len(trace)))
    np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy())
    _, v = _scalars(rrd, R.VOLTAGE, slot)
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
    slots = session_slots(trials, trace_extents(traces))

    seq, texts = rrd.column(R.EVENTS, "TextLog:text", "trial")
    _, levels = rrd.column(R.EVENTS, "TextLog:level", "trial")
    by_trial = {}
    for s, t, level in zip(seq, texts, levels, strict=True):
        by_trial.setdefault(int(s), []).append((t[0], level[0]))
    assert ("P02 trial 0 (#3): no traces in traces.parquet", "WARN") in by_trial[3]
    assert not len(_of_trial(rrd, R.FORCE, slots[("P02", 0)])[0])
    assert ("P01 trial 1: no drive_frequency_hz, particle path not drawn", "WARN") in by_trial[1]
    assert not _of_trial(rrd, R.PARTICLE_PATH, slots[("P01", 1)], "LineStrips2D:strips")[1]
    # the phasors need no frequency
    assert _of_trial(rrd, R.DQ_VELOCITY, slots[("P01", 1)], "Arrows2D:vectors")[1]


def test_a_trial_without_a_plane_clears_the_previous_one(tables, read_rrd, tmp_path: Path) -> None:
    """On session_time, latest-at would show the previous trial's arrows and ellipse during
    a trial that has none: such a trial clears them at its start; the others replace them."""
    trials, traces, meta = tables
    trials.loc[1, "drive_frequency_hz"] = np.nan  # P01 trial 1: no particle path
    traces = traces[~((traces.participant == "P02") & (traces.trial_index == 0))]
    rrd = read_rrd(write_recording(tmp_path / "c.rrd", trials, traces, session_meta=meta))
    slots = session_slots(trials, trace_extents(traces))

    def cleared(path: str) -> list[int]:
        if not any("Clear:is_recursive" in b.schema.names for b in rrd.batches[path]):
            return []
        return rrd.column(path, "Clear:is_recursive", "session_time")[0].tolist()

    no_particle = round(slots[("P01", 1)].offset_s * 1e9)
    no_trace = round(slots[("P02", 0)].offset_s * 1e9)
    assert cleared(R.PARTICLE) == [no_particle, no_trace]
    assert cleared(R.DQ_VELOCITY) == [no_trace]
    assert cleared(R.DQ_VOLTAGE) == [no_trace]
