"""Rerun recording and replay: written .rrd files read back with ``rerun.chunk.RrdReader``.

No test opens a viewer: the viewer entry points of `psychoclick.viewer.replay` are replaced by
functions that fail the test if called.
"""

from __future__ import annotations

import json
import socket
import urllib.request
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from psychoclick.cli import replay as replay_command
from psychoclick.cli.main import command_parser
from psychoclick.viewer import recording, replay
from psychoclick.viewer.recording import (
    RecordingOptions,
    change_points,
    decimate,
    entity_path,
    particle_paths_um,
    rotation_sense,
    window_mask,
    write_recording,
)

# The real viewer entry points, before the autouse fixture replaces them.
REAL_SPAWN_VIEWER = replay.spawn_viewer


def replay_main(argv: list[str], **kwargs: object) -> int:
    """``psychoclick replay ARGV`` (``environ`` and ``wait`` as psychoclick.cli.replay.run)."""
    return replay_command.run(command_parser("replay").parse_args(argv), **kwargs)


PARTICIPANTS = ("P01", "P02")
TRIALS_PER_PARTICIPANT = 3
DT_S = 1e-4
DRIVE_HZ = 34_200.0


# --------------------------------------------------------------------------- fixtures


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
        **{c: ref[:, k] for k, c in enumerate(recording.SETPOINT_COLUMNS)},
        **{c: u[:, k] for k, c in enumerate(recording.VELOCITY_COLUMNS)},
        **{c: v[:, k] for k, c in enumerate(recording.VOLTAGE_COLUMNS)},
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
    pd.DataFrame(trial_rows).to_csv(directory / "trials.csv", index=False)
    pd.concat(traces, ignore_index=True).to_parquet(directory / "traces.parquet", index=False)
    meta = {"session": directory.name, "protocol_name": "demo", "seed": 7,
            "versions": {"psychoclick": "0.1.0"}, "status": "complete"}  # fmt: skip
    (directory / "session.json").write_text(json.dumps(meta))
    return directory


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


def _tables(directory: Path) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    return (
        replay.read_trials(directory),
        pd.read_parquet(directory / "traces.parquet"),
        json.loads((directory / "session.json").read_text()),
    )


# --------------------------------------------------------------------------- reading back


def _read(path: Path) -> dict[str, list[pa.RecordBatch]]:
    """Record batches of the .rrd's recording store, by entity path."""
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    batches: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    for chunk in reader.stream().to_chunks():
        batches[chunk.entity_path].append(chunk.to_record_batch())
    return batches


def _column(
    batches: dict[str, list[pa.RecordBatch]],
    path: str,
    component: str,
    timeline: str = "trial_time",
) -> tuple[np.ndarray, list]:
    """(times in ns, values) of one temporal component of an entity, sorted by time."""
    parts = [b for b in batches[path] if component in b.schema.names and timeline in b.schema.names]
    assert parts, f"no {component} on {timeline} at {path}"
    table = pa.Table.from_batches(parts).combine_chunks()
    times = table[timeline].cast(pa.int64()).to_numpy()
    order = np.argsort(times, kind="stable")
    values = table[component].to_pylist()
    return times[order], [values[k] for k in order]


def _scalars(batches, path: str, timeline: str = "trial_time") -> tuple[np.ndarray, np.ndarray]:
    times, values = _column(batches, path, "Scalars:scalars", timeline)
    return times, np.asarray(values, dtype=np.float64)


def _sample_rows(times_ns: np.ndarray) -> np.ndarray:
    rows = np.round(times_ns / (DT_S * 1e9)).astype(np.int64)
    np.testing.assert_array_equal(rows * 100_000, times_ns)  # times are the 10 kHz grid
    return rows


# --------------------------------------------------------------------------- recording


def test_recording_matches_trials_and_traces(session_dir: Path, tmp_path: Path) -> None:
    trials, traces, meta = _tables(session_dir)
    out = write_recording(tmp_path / "session.rrd", trials, traces, session_meta=meta)
    assert out.stat().st_size > 0
    assert len(RrdReader(out).blueprints()) == 1
    batches = _read(out)

    offset_ns = 0
    for number, row in enumerate(trials.itertuples(index=False)):
        p, i = row.participant, row.trial_index
        trace = traces[(traces.participant == p) & (traces.trial_index == i)].reset_index()
        n = len(trace)

        # Force: logged samples are parquet samples, values unchanged, ending at the last one.
        times, force = _scalars(batches, entity_path("force", p, i, "measured"))
        rows = _sample_rows(times)
        assert rows[-1] == n - 1
        np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy()[rows])
        # ... and every sample of the 11 ms after f2 (a transient) is there.
        i_f2 = round(row.t_f2_s / DT_S)
        assert set(range(i_f2 - 10, i_f2 + 101)) <= set(rows.tolist())

        # Velocities: the four (d,q) columns, same samples.
        times_u, u = _scalars(batches, entity_path("velocity", p, i, "measured"))
        np.testing.assert_array_equal(times_u, times)
        np.testing.assert_array_equal(u, trace[list(recording.VELOCITY_COLUMNS)].to_numpy()[rows])

        # Set-points: change points held until the next one reproduce every 10 kHz sample.
        times_r, ref = _scalars(batches, entity_path("velocity", p, i, "setpoint"))
        held = ref[np.searchsorted(_sample_rows(times_r), np.arange(n), side="right") - 1]
        np.testing.assert_array_equal(held, trace[list(recording.SETPOINT_COLUMNS)].to_numpy())

        # f1 / f2 lines from trials.csv.
        _, thresholds = _scalars(batches, entity_path("force", p, i, "thresholds"))
        np.testing.assert_allclose(thresholds, [[row.f1_n, row.f2_n]] * 2)

        # session_time = offset + trial_time, offsets = cumulative trace durations.
        session_times, _ = _scalars(batches, entity_path("force", p, i, "measured"), "session_time")
        np.testing.assert_array_equal(session_times - times, offset_ns)
        offset_ns += n * 100_000

        # Events: start, f1, f2, release, answer, flags, on all three timelines.
        _, texts = _column(batches, entity_path("events", p, i), "TextLog:text")
        text = "\n".join(t[0] for t in texts)
        for needle in ("start", "f1 reached", "f2 reached", "release", f"answer: {row.response}"):
            assert needle in text, needle
        assert ("flags: no_f2, late" in text) == (row.flags == "no_f2;late")
        seq, _ = _column(batches, entity_path("events", p, i), "TextLog:text", "trial")
        assert set(seq.tolist()) == {number}

        # (d,q) arrows and particle path: decimated to 1 ms in the transients.
        times_a, arrows = _column(batches, entity_path("dq/velocity", p, i), "Arrows2D:vectors")
        rows_a = _sample_rows(times_a)
        assert len(rows_a) < n / 5
        uq = trace[["u_bd_m_s", "u_bq_m_s", "u_ld_m_s", "u_lq_m_s"]].to_numpy()[rows_a]
        np.testing.assert_allclose(np.asarray(arrows)[:, :2].reshape(-1, 4), uq, rtol=1e-6)
        _, strips = _column(batches, entity_path("particle", p, i, "path"), "LineStrips2D:strips")
        assert len(strips) == len(rows_a)

    # The trials table: one row per trial, in trials.csv order, with its values.
    seq, conditions = _column(batches, "/trials", "condition", "trial")
    np.testing.assert_array_equal(seq, np.arange(len(trials)))
    assert [c[0] for c in conditions] == trials["condition"].tolist()
    _, f2 = _column(batches, "/trials", "f2_n", "trial")
    np.testing.assert_allclose([v[0] for v in f2], trials["f2_n"])


def test_full_rate_option_logs_every_sample(session_dir: Path, tmp_path: Path) -> None:
    trials, traces, meta = _tables(session_dir)
    out = write_recording(
        tmp_path / "full.rrd",
        trials,
        traces,
        session_meta=meta,
        options=RecordingOptions(base_period_s=0.0),
    )
    batches = _read(out)
    p, i = "P02", 2
    trace = traces[(traces.participant == p) & (traces.trial_index == i)]
    times, force = _scalars(batches, entity_path("force", p, i, "measured"))
    np.testing.assert_array_equal(_sample_rows(times), np.arange(len(trace)))
    np.testing.assert_array_equal(force[:, 0], trace["force_n"].to_numpy())
    _, v = _scalars(batches, entity_path("voltage", p, i))
    np.testing.assert_array_equal(v, trace[list(recording.VOLTAGE_COLUMNS)].to_numpy())


def test_missing_trace_columns_are_named(session_dir: Path, tmp_path: Path) -> None:
    trials, traces, meta = _tables(session_dir)
    with pytest.raises(recording.RecordingInputError, match="v_lq_v"):
        write_recording(
            tmp_path / "x.rrd", trials, traces.drop(columns="v_lq_v"), session_meta=meta
        )


# --------------------------------------------------------------------------- replay


def test_replay_save_contains_only_the_selection(
    session_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sel.rrd"
    selection = ["--participant", "P02", "--trial", "1", "--trial", "2"]
    # environ={}: no display, which --save does not need.
    code = replay_main([str(session_dir), *selection, "--save", str(out)], environ={})
    assert code == 0
    assert "wrote" in capsys.readouterr().out
    batches = _read(out)
    recorded = {tuple(path.split("/")[2:4]) for path in batches if path.startswith("/force/")}
    assert recorded == {("P02", "trial_001"), ("P02", "trial_002")}

    # Numbers and session_time of the full session (P02's trials are rows 3-5).
    seq, participants = _column(batches, "/trials", "participant", "trial")
    assert seq.tolist() == [4, 5]
    assert [p[0] for p in participants] == ["P02", "P02"]
    trials, traces, meta = _tables(session_dir)
    full = _read(write_recording(tmp_path / "full.rrd", trials, traces, session_meta=meta))
    path = entity_path("force", "P02", 1, "measured")
    np.testing.assert_array_equal(
        _scalars(batches, path, "session_time")[0], _scalars(full, path, "session_time")[0]
    )
    # A selection is another recording for the viewer (same id would merge them).
    ids = {RrdReader(f).recordings()[0].recording_id for f in (out, tmp_path / "full.rrd")}
    assert len(ids) == 2


def test_no_display_says_what_to_do(
    session_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(replay, "has_display", lambda environ=None: False)
    assert replay_main([str(session_dir), "--trial", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--save FILE.rrd" in err and "rerun FILE.rrd" in err and "--web" in err


def test_native_viewer_paths(
    session_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With a display: the session's recording.rrd is opened as is, a selection is streamed."""
    monkeypatch.setattr(replay, "has_display", lambda environ=None: True)
    trials, traces, meta = _tables(session_dir)
    write_recording(session_dir / "recording.rrd", trials, traces, session_meta=meta)
    opened: list[Path] = []
    monkeypatch.setattr(replay, "open_in_viewer", opened.append)
    assert replay_main([str(session_dir)]) == 0
    assert opened == [session_dir / "recording.rrd"]

    streamed = tmp_path / "streamed.rrd"

    def fake_spawn(*, recording: rr.RecordingStream, default_blueprint: object, **_: object):
        # Where the viewer would be: a file sink, with the blueprint the viewer would get.
        recording.save(streamed, default_blueprint=default_blueprint)

    monkeypatch.setattr(replay, "spawn_viewer", REAL_SPAWN_VIEWER)
    monkeypatch.setattr(replay.rr, "spawn", fake_spawn)
    assert replay_main([str(session_dir), "--participant", "P01", "--trial", "2"]) == 0
    recorded = {
        tuple(path.split("/")[2:4]) for path in _read(streamed) if path.startswith("/voltage/")
    }
    assert recorded == {("P01", "trial_002")}
    assert len(RrdReader(streamed).blueprints()) == 1


def test_has_display() -> None:
    assert not replay.has_display({}, "linux")
    assert replay.has_display({"DISPLAY": ":0"}, "linux")
    assert replay.has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert replay.has_display({}, "darwin")


def test_unknown_selection_lists_what_exists(
    session_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert replay_main([str(session_dir), "--trial", "7", "--save", "x.rrd"]) == 2
    err = capsys.readouterr().err
    assert "unknown trial_index 7" in err and "P01: 0-2" in err and "P02: 0-2" in err
    assert replay_main([str(session_dir), "--participant", "P9"]) == 2
    assert "unknown participant 'P9': the session has 'P01', 'P02'" in capsys.readouterr().err


def test_missing_session_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert replay_main([str(tmp_path), "--save", str(tmp_path / "x.rrd")]) == 1
    assert "trials.csv" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_prints_a_url_that_serves_the_viewer(
    session_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    web_port, grpc_port = _free_port(), _free_port()
    pages: list[int] = []

    def visit() -> None:  # stands in for "serve until Ctrl-C"
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10) as page:
            pages.append(page.status)

    argv = [str(session_dir), "--trial", "0", "--web", "--web-port", str(web_port)]
    code = replay_main([*argv, "--grpc-port", str(grpc_port)], environ={}, wait=visit)
    assert code == 0 and pages == [200]
    out = capsys.readouterr().out
    assert f"http://localhost:{web_port}/?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy" in out


# --------------------------------------------------------------------------- pieces


def test_particle_path_is_the_phasor_ellipse_and_reverses() -> None:
    omega = 2 * np.pi * DRIVE_HZ
    u = 0.3
    zero, one = np.zeros(1), np.ones(1)
    path = particle_paths_um(u * one, zero, zero, u * one, omega, 64)[0]  # U_Ld = U_Bq = U
    assert path.shape == (65, 2)
    np.testing.assert_allclose(path[0], path[-1], atol=1e-12)  # closed
    np.testing.assert_allclose(np.hypot(path[:, 0], path[:, 1]), u / omega * 1e6)  # 1.4 um circle
    np.testing.assert_allclose(path[0], [0.0, u / omega * 1e6])  # theta = 0: w_B = U_Bq / w
    assert rotation_sense(u * one, zero, zero, u * one).tolist() == [-1]
    assert rotation_sense(u * one, zero, zero, -u * one).tolist() == [1]  # the click
    assert rotation_sense(zero, zero, zero, u * one).tolist() == [0]  # bending only: a line


def test_decimation_pieces() -> None:
    mask = window_mask(30, np.asarray([10, 12]), before=2, after=3)
    assert np.flatnonzero(mask).tolist() == list(range(8, 16))
    kept = decimate(30, mask, 1, 10)
    assert kept.tolist() == [0, 8, 9, 10, 11, 12, 13, 14, 15, 20, 29]
    steps = np.zeros((6, 2))
    steps[3:, 1] = 1.0
    assert change_points(steps).tolist() == [0, 3, 5]
    with pytest.raises(ValueError, match="'spatial_period_s' must be > 0"):
        RecordingOptions(spatial_period_s=0.0)
