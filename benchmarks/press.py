"""Benchmark: one paper study's presses (300 trials, 10 participants), batched (issue 3).

    python benchmarks/press.py

Prints the batched time (best of 3 after a warm-up; target 0.3 s) and the one-at-a-time
time of the same 300 presses from this run, and their ratio. The presses cover the whole
device path: force trace, sensor noise, DSP click logic, closed loop, tactile features.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from psychoclick.device.press_model import PressModel
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import PAPER_CONDITIONS, TrialSpec

TARGET_S = 0.3


def study_presses(seed: int = 0):
    ss = np.random.SeedSequence(seed)
    model = PressModel()
    specs, presses, seeds = [], [], []
    for p_ss in ss.spawn(10):
        rng = np.random.default_rng(p_ss)
        typical = model.participant_typical(rng)
        for k in range(30):
            specs.append(TrialSpec(condition=PAPER_CONDITIONS[("C0", "C1", "C2")[k % 3]]))
            presses.append(model.press(typical, rng))
            seeds.append(int(rng.integers(2**63)))
    return specs, presses, seeds


def main() -> int:
    specs, presses, seeds = study_presses()
    dev = SimulatedDevice()
    dev.reset(seed=0)
    dev.run_batch(specs[:3], presses[:3], seeds[:3])  # warm-up
    batched = []
    for _ in range(3):
        t0 = time.perf_counter()
        dev.run_batch(specs, presses, seeds)
        batched.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for s, p, sd in zip(specs, presses, seeds, strict=True):
        dev.run_trial(s, p, seed=sd)
    single = time.perf_counter() - t0
    b = min(batched)
    dur = sum(p.duration_s for p in presses)
    print(f"300 presses ({dur:.0f} s of simulated time at 10 kHz), 10 participants")
    print(f"  batched:          {b:.3f} s  (target {TARGET_S} s: {b / TARGET_S:.2f}x of it)")
    print(f"  one at a time:    {single:.3f} s  ({single / b:.1f}x the batched time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
