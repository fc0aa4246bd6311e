"""The click logic as the paper's DSP runs it, at the force sampling rate (10 kHz).

The DSP watches the force sensor: at f1 it switches modes on, at f2 it inverts U_B (or
switches the bending mode on, for C2), and on release it turns the drive off (section 4).

Robustness to sensor noise, two mechanisms:
* debouncing (ours, an estimate: the paper does not describe its DSP's filtering): a
  threshold counts as crossed when ``DEBOUNCE_SAMPLES`` = 2 consecutive
  readings are past it, so a single noise spike does not fire it; the event fires on the
  second sample, i.e. within one force sample of the first reading past the threshold;
* a one-way state machine idle -> on (f1) -> inverted (f2) -> released: each event fires at
  most once per press, and the release threshold (default 0.2 N, an estimate: the paper
  says only "when the user releases his finger") lies well below f1
  (hysteresis), so noise around f1 or f2 never re-triggers anything.
A press that never reaches f1 (or f2) is a valid trial: the event is missing and flagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from psychoclick.device.trial_spec import TrialSpec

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


@nb.njit(cache=True, nogil=True)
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
    at = {"f1": ev.k_f1, "f2": ev.k_f2, "never": None}
    end = ev.k_release if ev.k_release is not None else n
    cond = spec.condition
    ub, ul = spec.bending_setpoint, spec.longitudinal_setpoint
    k_on = [at[cond.bending_on], at[cond.longitudinal_on]]
    k_on = [-1 if k is None or k >= end else k for k in k_on]
    k_inv = at[cond.invert_bending_at]
    if k_inv is None or cond.bending_on == "never":
        k_inv = -1
    else:
        k_inv += int(round(spec.inversion_delay_s / sample_period_s))
        k_inv = k_inv if k_inv < end else -1
    cmd = np.empty((n, 4))
    enable = np.empty((n, 2), dtype=np.bool_)
    _drive_kernel(cmd, enable, k_on[0], k_on[1], end, k_inv, ub.real, ub.imag, ul.real, ul.imag)
    return cmd, enable


@nb.njit(cache=True, nogil=True)
def _drive_kernel(cmd, enable, k_b, k_l, end, k_inv, ubr, ubi, ulr, uli):  # pragma: no cover
    for k in range(cmd.shape[0]):
        on_b = k_b >= 0 and k_b <= k < end
        on_l = k_l >= 0 and k_l <= k < end
        sign = -1.0 if (k_inv >= 0 and k >= k_inv and on_b) else 1.0
        cmd[k, 0] = sign * ubr if on_b else 0.0
        cmd[k, 1] = sign * ubi if on_b else 0.0
        cmd[k, 2] = ulr if on_l else 0.0
        cmd[k, 3] = uli if on_l else 0.0
        enable[k, 0] = on_b
        enable[k, 1] = on_l


#: bits of the event flags in the batch functions (the order of ClickEvents.flags)
FLAG_BITS = (("no_f1", 1), ("no_f2", 2), ("no_release", 4))
THRESHOLD_CODES = {"f1": 0, "f2": 1, "never": 2}


def flags_from_bits(bits: int) -> tuple[str, ...]:
    return tuple(name for name, b in FLAG_BITS if bits & b)


@nb.njit(cache=True, inline="always")
def _first_run_above(x, start, stop, threshold, length):  # pragma: no cover - compiled
    """_first_run(x > threshold, start, length) on x[:stop], or -1."""
    run = 0
    for k in range(start, stop):
        run = run + 1 if x[k] > threshold else 0
        if run >= length:
            return k
    return -1


@nb.njit(cache=True, inline="always")
def _first_run_below(x, start, stop, threshold, length):  # pragma: no cover - compiled
    run = 0
    for k in range(start, stop):
        run = run + 1 if x[k] < threshold else 0
        if run >= length:
            return k
    return -1


@nb.njit(cache=True)
def _detect_kernel(force, offsets, lengths, f1, f2, release, debounce,
                   out):  # pragma: no cover - compiled; equal to detect_events (tested)
    for j in range(offsets.size):
        x = force[offsets[j]:offsets[j] + lengths[j]]
        m = x.size
        k_f1 = _first_run_above(x, 0, m, f1[j], debounce)
        k_f2 = -1
        k_rel = -1
        flags = 0
        if k_f1 < 0:
            flags = 1 | 2
        else:
            k_cand = _first_run_below(x, k_f1 + 1, m, release[j], debounce)
            k_f2 = _first_run_above(x, k_f1, m, f2[j], debounce)
            if k_f2 >= 0 and k_cand >= 0 and k_f2 > k_cand:
                k_f2 = -1
            if k_f2 < 0:
                flags |= 2
            k_rel = _first_run_below(x, (k_f2 if k_f2 >= 0 else k_f1) + 1, m, release[j], debounce)
            if k_rel < 0:
                flags |= 4
        out[j, 0] = k_f1
        out[j, 1] = k_f2
        out[j, 2] = k_rel
        out[j, 3] = flags


def detect_events_batch(force_n: np.ndarray, offsets: np.ndarray, lengths: np.ndarray, *,
                        f1_n: np.ndarray, f2_n: np.ndarray, release_n: np.ndarray,
                        debounce: int = DEBOUNCE_SAMPLES) -> np.ndarray:
    """:func:`detect_events` on many traces stored end to end in ``force_n`` (trace j is
    ``force_n[offsets[j]:][:lengths[j]]``). Returns (N, 4) int64: k_f1, k_f2, k_release
    (-1 for None) and the flags as :data:`FLAG_BITS`."""
    out = np.empty((len(offsets), 4), dtype=np.int64)
    _detect_kernel(force_n, np.ascontiguousarray(offsets, dtype=np.int64),
                   np.ascontiguousarray(lengths, dtype=np.int64),
                   *(np.ascontiguousarray(a, dtype=np.float64) for a in (f1_n, f2_n, release_n)),
                   int(debounce), out)
    return out


@nb.njit(cache=True)
def _release_kernel(force, offsets, lengths, release, debounce, out):  # pragma: no cover
    for j in range(offsets.size):
        o = offsets[j]
        out[j] = _first_run_below(force[o:o + lengths[j]], 0, lengths[j], release[j], debounce)


def find_release_batch(force_n: np.ndarray, offsets: np.ndarray, lengths: np.ndarray,
                       release_n: np.ndarray, debounce: int = DEBOUNCE_SAMPLES) -> np.ndarray:
    """:func:`find_release` from the start of each trace (-1 for None, no offset added)."""
    out = np.empty(len(offsets), dtype=np.int64)
    _release_kernel(force_n, np.ascontiguousarray(offsets, dtype=np.int64),
                    np.ascontiguousarray(lengths, dtype=np.int64),
                    np.ascontiguousarray(release_n, dtype=np.float64), int(debounce), out)
    return out


@nb.njit(cache=True)
def _window_kernel(k_f1, k_f2, k_rel, n, b_on, l_on, inv_at, inv_delay,
                   out):  # pragma: no cover - compiled; equal to drive_commands (tested)
    for j in range(n.size):
        at0 = k_f1[j]
        at1 = k_f2[j]
        end = k_rel[j] if k_rel[j] >= 0 else n[j]
        first = -1
        for m in range(2):
            code = b_on[j] if m == 0 else l_on[j]
            k_on = at0 if code == 0 else (at1 if code == 1 else -1)
            if k_on < 0 or k_on >= end:
                k_on = -1
            elif first < 0 or k_on < first:
                first = k_on
            out[j, m] = k_on
        k_inv = -1
        code = inv_at[j]
        k = at0 if code == 0 else (at1 if code == 1 else -1)
        if k >= 0 and b_on[j] != 2:
            k += inv_delay[j]
            if k < end:
                k_inv = k
        out[j, 2] = end
        out[j, 3] = k_inv
        # the plate is simulated from one sample before the first drive sample
        # (SimulatedDevice.run_features); nothing driven within the n samples: n
        if first < 0 or first >= n[j]:
            out[j, 4] = n[j]
        else:
            out[j, 4] = max(first - 1, 0)


def drive_windows(k_f1: np.ndarray, k_f2: np.ndarray, k_release: np.ndarray, n: np.ndarray,
                  bending_on: np.ndarray, longitudinal_on: np.ndarray,
                  invert_at: np.ndarray, inversion_delay_samples: np.ndarray) -> np.ndarray:
    """What :func:`drive_commands` does in n samples, as indices: (N, 5) int64 of the
    bending and longitudinal switch-on samples (-1: not on), the end of the drive, the
    inversion sample (-1: none) and the first sample to simulate (n: nothing driven).
    Threshold codes: :data:`THRESHOLD_CODES`."""
    out = np.empty((len(n), 5), dtype=np.int64)
    _window_kernel(*(np.ascontiguousarray(a, dtype=np.int64) for a in (
        k_f1, k_f2, k_release, n, bending_on, longitudinal_on, invert_at,
        inversion_delay_samples)), out)
    return out


@nb.njit(cache=True)
def _fill_kernel(windows, starts, ns, drive, cmd, enable):  # pragma: no cover - compiled
    for j in range(starts.size):
        start = starts[j]
        stop = min(windows[j, 2], ns[j])
        for m in range(2):
            k_on = windows[j, m]
            if k_on < 0:
                continue
            k_inv = windows[j, 3] if m == 0 else -1
            for k in range(max(k_on, start), stop):
                r = k - start
                inverted = k_inv >= 0 and k >= k_inv
                cmd[j, r, 2 * m] = drive[j, 4 * m + (2 if inverted else 0)]
                cmd[j, r, 2 * m + 1] = drive[j, 4 * m + (3 if inverted else 1)]
                enable[j, r, m] = True


def fill_drive(windows: np.ndarray, starts: np.ndarray, ns: np.ndarray, drive: np.ndarray,
               cmd: np.ndarray, enable: np.ndarray) -> None:
    """Write the drive of samples [starts[j], ns[j]) into cmd[j] (zeroed beforehand) and
    enable[j]. drive (N, 8): per mode the (d, q) command while on and after the inversion
    ([B, B inverted, L, L (unused)]): set-points in closed loop, voltages open loop."""
    _fill_kernel(np.ascontiguousarray(windows, dtype=np.int64),
                 np.ascontiguousarray(starts, dtype=np.int64),
                 np.ascontiguousarray(ns, dtype=np.int64),
                 np.ascontiguousarray(drive, dtype=np.float64), cmd, enable)
