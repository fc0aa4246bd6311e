"""The click logic as the paper's DSP runs it, at the force sampling rate (10 kHz).

The DSP watches the force sensor: at f1 it switches modes on, at f2 it inverts U_B (or
switches the bending mode on, for C2), and on release it turns the drive off (section 4).

Robustness to sensor noise, two mechanisms:
* debouncing: a threshold counts as crossed when ``DEBOUNCE_SAMPLES`` = 2 consecutive
  readings are past it, so a single noise spike does not fire it; the event fires on the
  second sample, i.e. within one force sample of the first reading past the threshold;
* a one-way state machine idle -> on (f1) -> inverted (f2) -> released: each event fires at
  most once per press, and the release threshold (default 0.2 N) lies well below f1
  (hysteresis), so noise around f1 or f2 never re-triggers anything.
A press that never reaches f1 (or f2) is a valid trial: the event is missing and flagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from .conditions import TrialSpec

DEBOUNCE_SAMPLES = 2
IDLE, ON, AFTER_F2, RELEASED = 0, 1, 2, 3
STATE_NAMES = {IDLE: "idle", ON: "on", AFTER_F2: "after_f2", RELEASED: "released"}


@dataclass(frozen=True, kw_only=True)
class ClickEvents:
    """Sample indices of the events (None when not reached) and the trial's flags."""

    k_f1: int | None
    k_f2: int | None
    k_release: int | None
    flags: tuple[str, ...]


@nb.njit(cache=True)
def _first_run_kernel(mask, start, length):  # pragma: no cover - compiled
    run = 0
    for k in range(start, mask.size):
        run = run + 1 if mask[k] else 0
        if run >= length:
            return k
    return -1


def _first_run(mask: np.ndarray, start: int, length: int) -> int | None:
    """Index of the last sample of the first run of ``length`` Trues at or after ``start``."""
    k = _first_run_kernel(np.ascontiguousarray(mask), int(start), int(length))
    return None if k < 0 else int(k)


def detect_events(force_n: np.ndarray, *, f1_n: float, f2_n: float, release_n: float,
                  debounce: int = DEBOUNCE_SAMPLES) -> ClickEvents:
    """Run the threshold logic on a measured force trace."""
    flags: list[str] = []
    k_f1 = _first_run(force_n > f1_n, 0, debounce)
    k_f2 = k_rel = None
    if k_f1 is None:
        flags += ["no_f1", "no_f2"]
    else:
        k_rel_candidate = _first_run(force_n < release_n, k_f1 + 1, debounce)
        k_f2 = _first_run(force_n > f2_n, k_f1, debounce)
        if k_f2 is not None and k_rel_candidate is not None and k_f2 > k_rel_candidate:
            k_f2 = None  # released before f2: a new press would be a new trial
        if k_f2 is None:
            flags.append("no_f2")
        k_rel = (_first_run(force_n < release_n, (k_f2 or k_f1) + 1, debounce))
        if k_rel is None:
            flags.append("no_release")
    return ClickEvents(k_f1=k_f1, k_f2=k_f2, k_release=k_rel, flags=tuple(flags))


def find_release(force_n: np.ndarray, start: int, release_n: float, offset: int = 0,
                 debounce: int = DEBOUNCE_SAMPLES) -> int | None:
    """The release as :func:`detect_events` finds it, searching ``force_n[start:]`` of a
    trace that begins at sample ``offset``."""
    k = _first_run(force_n < release_n, start, debounce)
    return None if k is None else k + offset


def state_trace(ev: ClickEvents, n: int) -> np.ndarray:
    state = np.zeros(n, dtype=np.int8)
    if ev.k_f1 is not None:
        state[ev.k_f1:] = ON
    if ev.k_f2 is not None:
        state[ev.k_f2:] = AFTER_F2
    if ev.k_release is not None:
        state[ev.k_release:] = RELEASED
    return state


def drive_commands(spec: TrialSpec, ev: ClickEvents, n: int, sample_period_s: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Set-points (n, 4) [U_Bd, U_Bq, U_Ld, U_Lq] and drive enable (n, 2) [B, L]."""
    cmd = np.zeros((n, 4))
    enable = np.zeros((n, 2), dtype=bool)
    at = {"f1": ev.k_f1, "f2": ev.k_f2, "never": None}
    end = ev.k_release if ev.k_release is not None else n
    cond = spec.condition
    ub, ul = spec.bending_setpoint, spec.longitudinal_setpoint
    for m, (on, vec) in enumerate(((cond.bending_on, ub), (cond.longitudinal_on, ul))):
        k_on = at[on]
        if k_on is None or k_on >= end:
            continue
        cmd[k_on:end, 2 * m] = vec.real
        cmd[k_on:end, 2 * m + 1] = vec.imag
        enable[k_on:end, m] = True
    k_inv = at[cond.invert_bending_at]
    if k_inv is not None and cond.bending_on != "never":
        k_inv += int(round(spec.inversion_delay_s / sample_period_s))
        if k_inv < end:
            cmd[k_inv:end, 0:2] *= -1.0
    return cmd, enable
