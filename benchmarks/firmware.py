"""Benchmark: the reference firmware (firmware/, issue 26).

    python benchmarks/firmware.py

Builds the firmware (make -C firmware), starts its host build and its STM32F405 build under
QEMU on 127.0.0.1 (both killed at the end) and prints, in one run:

* the sizes of the Cortex-M4 ELF (arm-none-eabi-size) against the F405's 1 MB of flash and
  192 KB of RAM;
* trials per second of the paper's trials through the host firmware (--speed max) against
  ``psychoclick emulate --speed max`` and the in-process simulation (batched and one at a
  time), and through the QEMU build;
* the control interrupt's instruction budget on the Cortex-M4 build: instructions executed
  per 100 us period (QEMU -icount shift=0: one instruction per nanosecond of virtual time,
  counted by a timer read at the interrupt's entry and exit), mean and worst, of the whole
  tick and of its parts (the core: click logic, the four PI loops, the record; the
  simulated plate behind the HAL), against the 16,800 cycles of a period at 168 MHz.
  Instructions are not cycles: a Cortex-M4 takes 1-3 cycles for most instructions, more for
  a division or a flash wait state; and the plate is simulated in software double precision
  (the M4F's FPU is single precision), which a board with its analog front-end does not run;
* the host build's real-time figures at --speed realtime (its SUMMARY: busy, late, overruns).
"""

from __future__ import annotations

import re
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from psychoclick.device import firmware  # noqa: E402
from psychoclick.device.serial_backend import SerialDevice  # noqa: E402
from psychoclick.device.simulated import SimulatedDevice  # noqa: E402

N_TRIALS = 40
N_QEMU = 3
PERIOD_CYCLES = 16_800  # 100 us at 168 MHz


def paper_trials(n: int):
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants, trial_draws

    study = load_protocol(ROOT / "protocols" / "paper.yaml").study()
    draws = [d for p in participants(study)[:3] for d in trial_draws(study, p)][:n]
    return [d.spec for d in draws], [d.press for d in draws], [d.device_seed for d in draws]


def emulator() -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "psychoclick", "emulate", "--tcp",
                             "127.0.0.1:0", "--speed", "max"], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    if not select.select([proc.stdout], [], [], 120)[0]:
        proc.kill()
        raise RuntimeError("the emulator did not start")
    return proc, proc.stdout.readline().split()[-1]


def rate(url: str, specs, presses, seeds, timeout_s: float = 1.0) -> float:
    with SerialDevice(url=url, timeout_s=timeout_s) as dev:
        dev.run_batch(specs[:1], presses[:1], seeds[:1])  # connected, warm
        t0 = time.perf_counter()
        dev.run_batch(specs, presses, seeds)
        return len(specs) / (time.perf_counter() - t0)


def throughput(host_url: str, qemu_url: str) -> None:
    specs, presses, seeds = paper_trials(N_TRIALS)
    sim = SimulatedDevice()
    sim.run_batch(specs[:4], presses[:4], seeds[:4])  # kernels loaded
    t0 = time.perf_counter()
    sim.run_batch(specs, presses, seeds)
    batch = N_TRIALS / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for s, p, d in zip(specs, presses, seeds, strict=True):
        sim.run_trial(s, p, seed=d)
    single = N_TRIALS / (time.perf_counter() - t0)
    proc, emu_url = emulator()
    try:
        emu = rate(emu_url, specs, presses, seeds)
    finally:
        proc.kill()
        proc.wait()
    fw = rate(host_url, specs, presses, seeds)
    # QEMU may run many times slower than real time on a loaded machine
    qemu = rate(qemu_url, specs[:N_QEMU], presses[:N_QEMU], seeds[:N_QEMU], timeout_s=30.0)
    print(f"trials per second ({N_TRIALS} paper trials, {N_QEMU} under QEMU):")
    print(f"  host firmware (--speed max)    {fw:7.2f}")
    print(f"  psychoclick emulate (max)      {emu:7.2f}   firmware / emulator   {fw / emu:5.2f}x")
    print(f"  in-process, batched            {batch:7.2f}   firmware / in-process {fw / batch:5.2f}x")
    print(f"  in-process, one at a time      {single:7.2f}   firmware / one by one {fw / single:5.2f}x")
    print(f"  STM32F405 build under QEMU     {qemu:7.2f}   QEMU / host firmware  {qemu / fw:5.3f}x")


LINE = re.compile(r"trial (\d+): (\d+) periods; tick mean (\d+) max (\d+) instructions; "
                  r"AFE mean (\d+) max (\d+); core mean (\d+) max (\d+); (\d+) overruns")


def budget(diag: Path) -> None:
    rows = [tuple(map(int, m.groups())) for m in map(LINE.match, diag.read_text().splitlines())
            if m]
    if not rows:
        print("instruction budget: no trial reported on QEMU's debug console")
        return
    periods = sum(r[1] for r in rows)

    def mean(i):
        return sum(r[i] * r[1] for r in rows) / periods

    def worst(i):
        return max(r[i] for r in rows)

    print(f"control interrupt, Cortex-M4 build under QEMU ({len(rows)} trials, {periods} "
          f"periods), instructions per 100 us period against {PERIOD_CYCLES} cycles at 168 MHz:")
    for name, i_mean, i_max in (("whole tick", 2, 3), ("core (click, PI, record)", 6, 7),
                                ("simulated plate (AFE)", 4, 5)):
        print(f"  {name:26s} mean {mean(i_mean):8.0f} ({mean(i_mean) / PERIOD_CYCLES:6.1%})   "
              f"worst {worst(i_max):6d} ({worst(i_max) / PERIOD_CYCLES:6.1%})")
    print("  (instructions, not cycles; the core's worst is the board's loop with its ADC and "
          "DAC in place of the plate)")


def realtime(url: str) -> None:
    specs, presses, seeds = paper_trials(3)
    with SerialDevice(url=url) as dev:
        for s, p, d in zip(specs, presses, seeds, strict=True):
            t0 = time.monotonic()
            r = dev.run_trial(s, p, seed=d)
            wall = time.monotonic() - t0
            m = dev.last_summary
            print(f"host firmware --speed realtime: {r.force_n.size} samples "
                  f"({r.force_n.size * 1e-4:.3f} s) in {wall:.3f} s; tick busy mean "
                  f"{m.busy_mean_us:.2f} us, max {m.busy_max_us:.1f} us; late max "
                  f"{m.late_max_us:.0f} us; {m.overruns} overruns of {m.n_samples} periods")


def main() -> int:
    for target in ("host", "stm32f405"):
        firmware.build(target)
    print(firmware.size_report())
    with tempfile.TemporaryDirectory() as tmp:
        diag = Path(tmp) / "usart2.txt"
        with (firmware.start("host", speed="max") as host,
              firmware.start("qemu", diag=diag) as qemu,
              firmware.start("host", speed="realtime") as rt):
            throughput(host.url, qemu.url)
            budget(diag)
            realtime(rt.url)
    return 0


if __name__ == "__main__":
    sys.exit(main())
