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


def detect_events(force_n: np.ndarray, *, f1_n: float, f2_n: float, release_n: float,
                  debounce: int = DEBOUNCE_SAMPLES) -> ClickEvents:
    """Run the threshold logic on a measured force trace: :func:`detect_events_batch` on
    one trace (the one implementation)."""
    force = np.ascontiguousarray(force_n, dtype=np.float64)
    row = detect_events_batch(force, np.zeros(1), np.array([force.size]), f1_n=np.array([f1_n]),
                              f2_n=np.array([f2_n]), release_n=np.array([release_n]),
                              debounce=debounce)[0]
    k = [None if v < 0 else int(v) for v in row[:3]]
    return ClickEvents(k_f1=k[0], k_f2=k[1], k_release=k[2], flags=flags_from_bits(int(row[3])))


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
    """Set-points (n, 4) [U_Bd, U_Bq, U_Ld, U_Lq] and drive enable (n, 2) [B, L]:
    :func:`drive_windows` and :func:`fill_drive` on one trial (the one implementation)."""
    b_on, l_on, inv_at, delay = spec_codes(spec, sample_period_s)
    win = drive_windows(*(np.array([-1 if k is None else k]) for k in
                          (ev.k_f1, ev.k_f2, ev.k_release)), np.array([n]), np.array([b_on]),
                        np.array([l_on]), np.array([inv_at]), np.array([delay]))
    cmd = np.zeros((1, n, 4))
    enable = np.zeros((1, n, 2), dtype=np.bool_)
    fill_drive(win, np.zeros(1), np.array([n]), drive_table(setpoint_rows(spec))[None], cmd,
               enable)
    return cmd[0], enable[0]


def spec_codes(spec: TrialSpec, sample_period_s: float) -> tuple[int, int, int, int]:
    """A spec's condition program as :func:`drive_windows` takes it: the threshold codes of
    the bending and longitudinal switch-on and of the inversion, and the inversion delay in
    samples."""
    cond = spec.condition
    return (THRESHOLD_CODES[cond.bending_on], THRESHOLD_CODES[cond.longitudinal_on],
            THRESHOLD_CODES[cond.invert_bending_at],
            int(round(spec.inversion_delay_s / sample_period_s)))


def setpoint_rows(spec: TrialSpec) -> np.ndarray:
    """(2, 4): the set-points [U_Bd, U_Bq, U_Ld, U_Lq] while the modes are on, before and
    after the inversion (U_B * -1)."""
    ub, ul = spec.bending_setpoint, spec.longitudinal_setpoint
    return np.array([[ub.real, ub.imag, ul.real, ul.imag],
                     [ub.real * -1.0, ub.imag * -1.0, ul.real, ul.imag]])


def drive_table(rows: np.ndarray) -> np.ndarray:
    """(8,): :func:`fill_drive`'s drive of a trial from its two rows (:func:`setpoint_rows`,
    or the open-loop voltages of those rows): per mode the (d, q) command while on and
    after the inversion."""
    return np.array([rows[0, 0], rows[0, 1], rows[1, 0], rows[1, 1], rows[0, 2], rows[0, 3],
                     0.0, 0.0])


#: bits of the event flags in the batch functions (the order of ClickEvents.flags)
FLAG_BITS = (("no_f1", 1), ("no_f2", 2), ("no_release", 4))
THRESHOLD_CODES = {"f1": 0, "f2": 1, "never": 2}


def flags_from_bits(bits: int) -> tuple[str, ...]:
    return tuple(name for name, b in FLAG_BITS if bits & b)


@nb.njit(cache=True, inline="always")
def _first_run_above(x, start, stop, threshold, length):  # pragma: no cover - compiled
    """The last index of the first run of ``length`` readings above ``threshold`` in
    x[start:stop], or -1."""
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
                   out):  # pragma: no cover - compiled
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
    """The first release (``debounce`` readings below ``release_n``) from the start of each
    trace (-1 for None)."""
    out = np.empty(len(offsets), dtype=np.int64)
    _release_kernel(force_n, np.ascontiguousarray(offsets, dtype=np.int64),
                    np.ascontiguousarray(lengths, dtype=np.int64),
                    np.ascontiguousarray(release_n, dtype=np.float64), int(debounce), out)
    return out


@nb.njit(cache=True)
def _window_kernel(k_f1, k_f2, k_rel, n, b_on, l_on, inv_at, inv_delay,
                   out):  # pragma: no cover - compiled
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
