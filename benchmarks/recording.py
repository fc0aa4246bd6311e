"""Benchmark of `psychoclick.viewer.recording.write_recording`: time and .rrd size.

Builds a synthetic session in the data-format contract (default: 300 trials of ~1 s at
10 kHz, ~3M trace rows, 10 participants) and writes its recording. The budget is <= 10 s
and <= ~80 MB on a 2-core machine (issue 15's layout: 4.0 s and 44 MB, against 9.7 s and
69 MB for one entity per participant and trial, measured under load).

The traces imitate the simulator closely enough for the sizes to be representative: a
press/release force profile, set-point steps at f1 (ellipse on) and f2 (U_Bq reversed),
first-order velocity responses, voltage spikes at the steps, and measurement noise on
every measured channel (noise is the worst case for the .rrd size: it does not compress).

    PYTHONPATH=. .venv/bin/python benchmarks/recording.py [--trials 300] [--out FILE.rrd]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import lfilter

from psychoclick.record.format import (
    RECORDING_FILE,
    SETPOINT_COLUMNS,
    TRIAL_COLUMN_NAMES,
    VELOCITY_COLUMNS,
    VOLTAGE_COLUMNS,
)
from psychoclick.viewer.decimation import RecordingOptions
from psychoclick.viewer.recording import write_recording

SAMPLE_RATE_HZ = 10_000.0
DRIVE_HZ = 34_200.0


def synthetic_trial(
    rng: np.random.Generator, *, duration_s: float, f1_n: float, f2_n: float, reverse: bool
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """One trial's trace columns and its event times (s, NaN if not reached)."""
    dt = 1.0 / SAMPLE_RATE_HZ
    n = int(round(duration_s / dt))
    t = np.arange(n) * dt
    peak = rng.uniform(1.3, 2.0) * f2_n
    force = peak * np.sin(np.pi * t / duration_s) ** 2 + rng.normal(0.0, 0.005, n)

    above_f1 = np.flatnonzero(force >= f1_n)
    above_f2 = np.flatnonzero(force >= f2_n)
    i_f1 = int(above_f1[0]) if len(above_f1) else n
    i_f2 = int(above_f2[0]) if len(above_f2) else n
    after_peak = np.flatnonzero((np.arange(n) > np.argmax(force)) & (force < 0.5 * f1_n))
    i_rel = int(after_peak[0]) if len(after_peak) else n

    state = np.zeros(n, dtype=np.int8)
    state[i_f1:] = 1
    state[i_f2:] = 2
    state[i_rel:] = 3

    u_set = 0.3
    ref = np.zeros((n, 4))  # in COMPONENTS order: bd bq ld lq
    ref[i_f1:i_rel, 1] = u_set
    ref[i_f1:i_rel, 2] = u_set
    if reverse:
        ref[i_f2:i_rel, 1] = -u_set

    # First-order closed loop (2 ms at 5 %: tau = t_r / 3) and a plant-inverse voltage,
    # which spikes at each step like paper Fig. 8.
    tau = 0.002 / 3.0
    a = np.exp(-dt / tau)
    u = lfilter([1.0 - a], [1.0, -a], ref, axis=0) + rng.normal(0.0, 0.002, (n, 4))
    gain, tau_plant = 0.0467, 0.00455
    du = np.vstack([np.zeros((1, 4)), np.diff(u, axis=0)]) / dt
    v = (u + tau_plant * lfilter([1.0 - a], [1.0, -a], du, axis=0)) / gain
    v += rng.normal(0.0, 0.2, (n, 4))

    omega = 2.0 * np.pi * DRIVE_HZ
    amplitude_um = 2e6 * np.hypot(u[:, 0], u[:, 1]) / omega  # peak to peak
    mu = 0.8 * (1.0 - 0.8 * (1.0 - np.exp(-amplitude_um / 1.0))) + rng.normal(0.0, 0.002, n)
    u_l2 = u[:, 2] ** 2 + u[:, 3] ** 2
    u_b2 = u[:, 0] ** 2 + u[:, 1] ** 2
    sense = (u[:, 3] * u[:, 0] - u[:, 2] * u[:, 1]) / (u_l2 + u_b2 + 1e-6)
    lateral = 0.2 * mu * np.clip(force, 0.0, None) * 2.0 * sense + rng.normal(0.0, 0.002, n)

    columns = {
        "t_s": t,
        "force_n": force,
        "state": state,
        **{c: ref[:, k] for k, c in enumerate(SETPOINT_COLUMNS)},
        **{c: u[:, k] for k, c in enumerate(VELOCITY_COLUMNS)},
        **{c: v[:, k] for k, c in enumerate(VOLTAGE_COLUMNS)},
        "friction_coefficient": mu,
        "lateral_force_n": lateral,
    }
    events = {
        name: (float(t[i]) if i < n else float("nan"))
        for name, i in (("t_f1_s", i_f1), ("t_f2_s", i_f2), ("t_release_s", i_rel))
    }
    return columns, events


def synthetic_session(
    n_trials: int = 300, n_participants: int = 10, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """(trials, traces, session_meta) of a synthetic session in the data-format contract."""
    rng = np.random.default_rng(seed)
    session = "bench-20250101T000000Z"
    per_participant = -(-n_trials // n_participants)
    trial_rows, trace_frames = [], []
    for k in range(n_trials):
        participant = f"P{k // per_participant + 1:02d}"
        index = k % per_participant
        condition = ("C0", "C1", "C2")[k % 3]
        catch = condition == "C0"
        f1, f2 = 0.7, 1.2
        columns, events = synthetic_trial(
            rng, duration_s=rng.uniform(0.9, 1.1), f1_n=f1, f2_n=f2, reverse=condition == "C1"
        )
        response = "no" if catch else ("yes" if rng.random() < 0.8 else "no")
        n = len(columns["t_s"])
        trace_frames.append(
            pd.DataFrame({"participant": [participant] * n, "trial_index": index, **columns})
        )
        trial_rows.append(
            {
                # every column of the data format (psychoclick.record.format), these set
                **dict.fromkeys(TRIAL_COLUMN_NAMES, ""),
                "session": session,
                "participant": participant,
                "trial_index": index,
                "block": index // 3,
                "condition": condition,
                "is_practice": False,
                "is_catch": catch,
                "response": response,
                "correct": response == ("no" if catch else "yes"),
                "stimulus_parameter": "",
                "stimulus_level": float("nan"),
                "f1_n": f1,
                "f2_n": f2,
                "u_b_m_s": 0.3,
                "u_l_m_s": 0.3,
                "ellipse_phase_deg": 90.0,
                "drive_frequency_hz": DRIVE_HZ,
                **events,
                "flags": "" if np.isfinite(events["t_f2_s"]) else "no_f2",
                "peak_force_n": float(columns["force_n"].max()),
                "p_yes": 0.8,
                "seed": int(rng.integers(2**31)),
            }
        )
    meta = {
        "session": session,
        "protocol_name": "bench",
        "seed": seed,
        "versions": {"psychoclick": "0.1.0"},
        "status": "complete",
        "n_trials_planned": n_trials,
    }
    return pd.DataFrame(trial_rows), pd.concat(trace_frames, ignore_index=True), meta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=300)
    parser.add_argument("--participants", type=int, default=10)
    parser.add_argument("--out", type=Path, default=None, help="keep the .rrd here")
    parser.add_argument("--full-rate", action="store_true", help="scalar traces at 10 kHz")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    trials, traces, meta = synthetic_session(args.trials, args.participants)
    t_build = time.perf_counter() - t0
    options = RecordingOptions(base_period_s=0.0) if args.full_rate else RecordingOptions()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp) / RECORDING_FILE
        t0 = time.perf_counter()
        write_recording(out, trials, traces, session_meta=meta, options=options)
        t_write = time.perf_counter() - t0
        size = out.stat().st_size
    print(
        f"{len(trials)} trials, {len(traces):,} trace rows (synthetic, built in {t_build:.1f} s)\n"
        f"write_recording: {t_write:.2f} s, {size / 1e6:.1f} MB "
        f"({size / len(trials) / 1e3:.0f} kB per trial)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
