"""Benchmark: the device path over the wire protocol (issue 14, item 6).

    python benchmarks/wire.py

Starts ``psychoclick emulate`` twice on 127.0.0.1 (``--speed max`` and ``--speed
realtime``; both killed at the end) and prints, in one run:

* trials per second of the paper's trials through the emulator at max speed, against the
  in-process simulation (batched, and one trial at a time);
* bytes per second on the wire at 10 kHz, per decimation factor, for the hardware's stream
  (force, 4 velocities, 4 voltages) and the emulator's (plus the true force), against USB
  full speed (1.216 MB/s of bulk transfers at most);
* the emulator's real-time margin at realtime speed: the time its work takes per 100 us
  sample period (encoding and writing the frames), and how late its frames left;
* the 99th percentile of the time from a host SETPOINT command to the arrival of the
  sample in which the device applies it (and to its acknowledgement);
* the host's CPU use while a trial streams in real time.
"""

from __future__ import annotations

import select
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from psychoclick.device import wire  # noqa: E402
from psychoclick.device.serial_backend import SerialDevice, configure_message  # noqa: E402
from psychoclick.device.simulated import SimulatedDevice  # noqa: E402
from psychoclick.physics.finger import FingerLoad  # noqa: E402

N_TRIALS = 40
DECIMATIONS = (1, 2, 5, 10)
USB_FS_BULK_B_S = 19 * 64 * 1000  # 19 bulk packets of 64 bytes per 1 ms frame
T = 1e-4


def start(speed: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "psychoclick", "emulate", "--tcp",
                             "127.0.0.1:0", "--speed", speed], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    if not select.select([proc.stdout], [], [], 120)[0]:
        proc.kill()
        raise RuntimeError("the emulator did not start")
    return proc, proc.stdout.readline().split()[-1]


def paper_trials(n: int):
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants, trial_draws

    study = load_protocol(ROOT / "protocols" / "paper.yaml").study()
    draws = [d for p in participants(study)[:3] for d in trial_draws(study, p)][:n]
    return [d.spec for d in draws], [d.press for d in draws], [d.device_seed for d in draws]


def throughput(url: str) -> None:
    specs, presses, seeds = paper_trials(N_TRIALS)
    sim = SimulatedDevice()
    sim.run_batch(specs[:4], presses[:4], seeds[:4])  # kernels loaded
    t0 = time.perf_counter()
    sim.run_batch(specs, presses, seeds)
    batch = N_TRIALS / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for args in zip(specs, presses, seeds, strict=True):
        sim.run_trial(args[0], args[1], seed=args[2])
    single = N_TRIALS / (time.perf_counter() - t0)
    with SerialDevice(url=url) as dev:
        dev.run_batch(specs[:2], presses[:2], seeds[:2])
        t0 = time.perf_counter()
        dev.run_batch(specs, presses, seeds)
        serial = N_TRIALS / (time.perf_counter() - t0)
    print(f"trials per second ({N_TRIALS} paper trials): in-process batched {batch:6.1f}, "
          f"in-process one at a time {single:6.1f}, through the emulator (--speed max) "
          f"{serial:6.1f} ({serial / batch:.2f} x batched, {serial / single:.2f} x one at a "
          f"time)")


def bandwidth(url: str) -> None:
    specs, presses, seeds = paper_trials(6)
    print("bytes per second on the wire at 10 kHz (device -> host, frames included):")
    for label, simulate_press in (("hardware stream: force, u, v", False),
                                  ("emulator stream: + true force", True)):
        row = []
        for d in DECIMATIONS:
            with SerialDevice(url=url, decimation=d, simulate_press=simulate_press) as dev:
                before, samples = dev.link.bytes_in, 0
                for spec, press, seed in zip(specs, presses, seeds, strict=True):
                    dev.run_trial(spec, press, seed=seed)
                    samples += dev.last_summary.n_samples
                rate = (dev.link.bytes_in - before) / (samples * T)
            row.append(f"D={d}: {rate / 1e3:6.1f} kB/s ({rate / USB_FS_BULK_B_S:5.1%} of USB FS)")
        print(f"  {label:31s} " + ", ".join(row))


def realtime(url: str) -> None:
    specs, presses, seeds = paper_trials(4)
    summaries, cpu, wall = [], 0.0, 0.0
    with SerialDevice(url=url) as dev:
        for spec, press, seed in zip(specs, presses, seeds, strict=True):
            c0, t0 = time.process_time(), time.perf_counter()
            dev.run_trial(spec, press, seed=seed)
            cpu += time.process_time() - c0
            wall += time.perf_counter() - t0
            summaries.append(dev.last_summary)
    busy = np.array([s.busy_mean_us for s in summaries])
    print(f"real time (--speed realtime, {len(summaries)} trials): work per 100 us period "
          f"{busy.mean():.2f} us mean, {max(s.busy_max_us for s in summaries):.2f} us worst "
          f"frame (margin {100 - busy.mean():.1f} us); frames late by at most "
          f"{max(s.late_max_us for s in summaries) / 1e3:.2f} ms, "
          f"{sum(s.overruns for s in summaries)} later than 1 ms")
    print(f"host CPU while streaming in real time: {cpu / wall:.1%} of one core "
          f"({wall:.1f} s of trials)")


def setpoint_latency(url: str, trials: int = 3) -> None:
    """SETPOINT every 20 ms of a press (closed loop, both modes on); the time from sending
    it to the arrival of the SAMPLES frame that holds the sample where it applies."""
    specs, presses, seeds = paper_trials(12)
    runs = [(s, p, d) for s, p, d in zip(specs, presses, seeds, strict=True)
            if s.condition.name == "C1"][:trials]
    to_sample, to_ack = [], []
    with SerialDevice(url=url) as dev:
        link = dev.link
        for trial_id, (spec, press, seed) in enumerate(runs, start=1):
            cfg = configure_message(spec, FingerLoad(), sample_period_s=T, channels=7,
                                    decimation=1, samples_per_frame=25,
                                    tail_samples=wire.NO_LIMIT, max_samples=wire.NO_LIMIT)
            sim = wire.SimTrial(seed=seed, peak_force_n=press.peak_force_n,
                                press_rate_n_s=press.press_rate_n_s, hold_s=press.hold_s,
                                release_rate_n_s=press.release_rate_n_s)
            dev._request(cfg, sim, wire.Arm(trial_id=trial_id))
            sent, applied, received, next_at, flip = {}, {}, 0, 0, False
            unacked, ended = set(), False
            # until the SUMMARY and the ACK of every SETPOINT (one sent on the last SAMPLES
            # frame is acknowledged after the SUMMARY, between trials)
            while not ended or unacked:
                m = link.receive()
                now = time.perf_counter()
                if isinstance(m, wire.Ack):
                    unacked.discard(m.acked_seq)
                    continue
                if ended:
                    continue
                if isinstance(m, wire.Samples):
                    received = m.first_sample + m.values.shape[0]
                    for seq, k in list(applied.items()):
                        if k < received:
                            to_sample.append(now - sent.pop(seq))
                            del applied[seq]
                    if received >= next_at and not sent:
                        u = 0.25 if flip else 0.3
                        flip = not flip
                        seq = link.send(wire.Setpoint(u_bd_m_s=0.0, u_bq_m_s=u, u_ld_m_s=u,
                                                      u_lq_m_s=0.0))
                        sent[seq] = time.perf_counter()
                        unacked.add(seq)
                        next_at = received + 200
                elif isinstance(m, wire.Event) and m.kind == wire.EV_SETPOINT_APPLIED:
                    applied[m.ref_seq] = m.sample_index
                    to_ack.append(now - sent[m.ref_seq])
                elif isinstance(m, wire.Summary):
                    ended = True
    ms = 1e3 * np.array(to_sample)
    print(f"set-point latency ({ms.size} SETPOINT commands at --speed realtime): to the "
          f"sample that applies it p50 {np.percentile(ms, 50):.2f} ms, p99 "
          f"{np.percentile(ms, 99):.2f} ms; to its acknowledgement p99 "
          f"{np.percentile(1e3 * np.array(to_ack), 99):.2f} ms (the emulator re-simulates the "
          f"trial for each; frames of 25 samples = 2.5 ms)")


def main() -> int:
    procs = []
    try:
        fast, fast_url = start("max")
        procs.append(fast)
        slow, slow_url = start("realtime")
        procs.append(slow)
        throughput(fast_url)
        bandwidth(fast_url)
        realtime(slow_url)
        setpoint_latency(slow_url)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
