"""The normal force of a press over a trial, sample by sample (compiled), and the force sensor.

The press itself (its four numbers and how they vary) is :mod:`psychoclick.device.press_model`.

A press is a minimum-jerk rise from 0 to the peak force, a hold, and a minimum-jerk fall back
to 0, preceded by an approach and followed by a tail. The force sensor (10 kHz) adds white
Gaussian noise (:class:`SensorNoise`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from psychoclick.device.press_model import APPROACH_S, TAIL_S, PressArrays, PressProfile
from psychoclick.physics.controller import SAMPLE_PERIOD_S


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def force_samples(press: PressProfile, k0: int, k1: int,
                  sample_period_s: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """The true normal force at samples k0 <= k < k1 (from t = 0, the approach), in N."""
    out = np.empty(max(k1 - k0, 0))
    _force_kernel(out, k0, sample_period_s, press.peak_force_n, APPROACH_S, press.rise_s,
                  press.hold_s, press.fall_s)
    return out


@nb.njit(cache=True, inline="always")
def _force_value(t, peak, approach, rise, t_hold, t_down, fall):  # pragma: no cover
    """The true force at time t (s): the minimum-jerk rise, hold and fall (module docstring)."""
    if t < approach:
        f = 0.0
    elif t < t_hold:
        x = (t - approach) / rise
        f = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    elif t < t_down:
        f = 1.0
    else:
        x = min((t - t_down) / fall, 1.0)
        f = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
    return peak * f


@nb.njit(cache=True, nogil=True)
def _force_kernel(out, k0, period, peak, approach, rise, hold, fall):  # pragma: no cover
    t_hold = approach + rise
    t_down = t_hold + hold
    for j in range(out.size):
        out[j] = _force_value((k0 + j) * period, peak, approach, rise, t_hold, t_down, fall)


def n_samples(press: PressProfile, sample_period_s: float = SAMPLE_PERIOD_S) -> int:
    return int(np.ceil(press.duration_s / sample_period_s))


def force_trace(press: PressProfile, *, sample_period_s: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """The true normal force of a press, sampled from t = 0 (approach) to the tail, in N."""
    return force_samples(press, 0, n_samples(press, sample_period_s), sample_period_s)


#: noise margin of the segment bounds: a reading this many noise sd from the true force
#: has probability < 1e-15 (P(|z| > 8) = 1.2e-15)
MARGIN_SD = 8.0


def segment_bounds(press: PressProfile, release_n: float, noise_n: float,
                   sample_period_s: float = SAMPLE_PERIOD_S) -> tuple[int, int, int]:
    """(end of the rise, start of the low fall, n): the sensor-noise segments.

    The low fall starts where the falling true force drops below release_n + 8 sd: before
    it no reading can fall below the release threshold (probability < 1e-15), so the
    release is found in the low-fall segment alone.
    """
    n = n_samples(press, sample_period_s)
    k_rise = min(int(np.ceil((APPROACH_S + press.rise_s) / sample_period_s)), n)
    t_down = APPROACH_S + press.rise_s + press.hold_s
    level = (release_n + MARGIN_SD * noise_n) / press.peak_force_n
    if level >= 1.0:
        t_low = t_down
    else:
        # invert the minimum-jerk fall 1 - mj(x) = level
        x = float(_invert_min_jerk(1.0 - level))
        t_low = t_down + x * press.fall_s
    k_low = min(max(int(np.floor(t_low / sample_period_s)), k_rise), n)
    return k_rise, k_low, n


@nb.njit(cache=True)
def _invert_min_jerk(y: float) -> float:  # pragma: no cover - compiled
    # bisection; math.pow is the C pow Python's ``mid**3`` calls (a product would round
    # differently and could move a segment bound by one sample)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if math.pow(mid, 3.0) * (10 - 15 * mid + 6 * mid * mid) < y:
            lo = mid
        else:
            hi = mid
    return lo


#: relative margin of the rise bisection: far above the rounding of the force formula
#: (~1e-13 relative), far below any physical resolution
_BISECT_MARGIN = 1e-9


@nb.njit(cache=True)
def _first_above(k_rise, threshold, period, peak, rise, t_hold, t_down,
                 fall):  # pragma: no cover - compiled
    """The first k < k_rise whose true force exceeds ``threshold`` (-1: none), as a scan
    from k = 0 finds it, without evaluating every sample: the force rises monotonically on
    [0, k_rise), so a bisection finds a k0 whose computed force is <= threshold (1 - 1e-9);
    every earlier sample is then below threshold even with rounding (the computed values
    are monotone to ~1e-13 relative), and the scan starts at k0."""
    if k_rise <= 0:
        return -1
    low = threshold * (1.0 - _BISECT_MARGIN)
    lo = 0
    hi = k_rise - 1
    if _force_value(lo * period, peak, APPROACH_S, rise, t_hold, t_down, fall) <= low:
        if _force_value(hi * period, peak, APPROACH_S, rise, t_hold, t_down, fall) <= low:
            return -1  # even the last sample is below: no sample can pass threshold
        while hi - lo > 1:  # invariant: f(lo) <= low < f(hi)
            mid = (lo + hi) // 2
            if _force_value(mid * period, peak, APPROACH_S, rise, t_hold, t_down, fall) <= low:
                lo = mid
            else:
                hi = mid
    for k in range(lo, k_rise):
        if _force_value(k * period, peak, APPROACH_S, rise, t_hold, t_down, fall) > threshold:
            return k
    return -1


@nb.njit(cache=True)
def _bounds_kernel(peak, rate, hold, rel, f2, release, noise, period, debounce,
                   out):  # pragma: no cover - compiled; equal to the scalar functions (tested)
    for j in range(peak.size):
        # PressProfile.rise_s, fall_s, duration_s and n_samples, in the same operation order
        rise = 15 * peak[j] / (8 * rate[j])
        fall = 15 * peak[j] / (8 * rel[j])
        duration = APPROACH_S + rise + hold[j] + fall + TAIL_S
        n = int(math.ceil(duration / period))
        # segment_bounds
        k_rise = min(int(math.ceil((APPROACH_S + rise) / period)), n)
        t_hold = APPROACH_S + rise
        t_down = APPROACH_S + rise + hold[j]
        level = (release[j] + MARGIN_SD * noise) / peak[j]
        if level >= 1.0:
            t_low = t_down
        else:
            t_low = t_down + _invert_min_jerk(1.0 - level) * fall
        k_low = min(max(int(math.floor(t_low / period)), k_rise), n)
        # the rise is read until 8 sd past f2 (plus the debounce), the low fall until 8 sd
        # below the release threshold (SimulatedDevice.run_features)
        k_need = k_rise
        above = f2[j] + MARGIN_SD * noise
        k = _first_above(k_rise, above, period, peak[j], rise, t_hold, t_down, fall)
        if k >= 0:
            k_need = min(k + debounce + 1, k_rise)
        k_stop = n - k_low
        below = release[j] - MARGIN_SD * noise
        for k in range(k_low, n):
            if _force_value(k * period, peak[j], APPROACH_S, rise, t_hold, t_down, fall) < below:
                k_stop = min(k - k_low + debounce + 1, n - k_low)
                break
        out[j, 0] = n
        out[j, 1] = k_rise
        out[j, 2] = k_low
        out[j, 3] = k_need
        out[j, 4] = k_stop


def read_bounds(presses: PressArrays, f2_n: np.ndarray, release_n: np.ndarray, noise_n: float,
                debounce: int, sample_period_s: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """(N, 5) int64 per press: n, k_rise, k_low (:func:`segment_bounds`), and how much of the
    rise and of the low fall the feature path reads: k_need (the rise up to the first true
    force 8 sd past f2, plus the debounce) and k_stop (the low fall up to the first true
    force 8 sd below the release threshold, plus the debounce)."""
    out = np.empty((len(presses), 5), dtype=np.int64)
    _bounds_kernel(presses.peak_force_n, presses.press_rate_n_s, presses.hold_s,
                   presses.release_rate_n_s, np.ascontiguousarray(f2_n, dtype=np.float64),
                   np.ascontiguousarray(release_n, dtype=np.float64), float(noise_n),
                   float(sample_period_s), int(debounce), out)
    return out


@nb.njit(cache=True)
def _ranges_kernel(peak, rate, hold, rel, rows, starts, counts, offsets, period, add,
                   out):  # pragma: no cover - compiled
    for j in range(rows.size):
        i = rows[j]
        rise = 15 * peak[i] / (8 * rate[i])
        fall = 15 * peak[i] / (8 * rel[i])
        t_hold = APPROACH_S + rise
        t_down = t_hold + hold[i]
        o = offsets[j]
        for k in range(counts[j]):
            f = _force_value((starts[j] + k) * period, peak[i], APPROACH_S, rise, t_hold,
                             t_down, fall)
            # a + b == b + a exactly: adding to the noise in place gives force + noise
            out[o + k] = out[o + k] + f if add else f


def force_ranges(presses: PressArrays, rows: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                 offsets: np.ndarray, out: np.ndarray,
                 sample_period_s: float = SAMPLE_PERIOD_S, *, add: bool = False) -> None:
    """``out[offsets[j]:][:counts[j]]`` = the true force of press ``rows[j]`` at samples
    ``starts[j]`` ... (the values of :func:`force_samples`); with ``add``, that force plus
    what ``out`` holds (the sensor noise: a measured trace)."""
    _ranges_kernel(presses.peak_force_n, presses.press_rate_n_s, presses.hold_s,
                   presses.release_rate_n_s, *(np.ascontiguousarray(a, dtype=np.int64)
                                               for a in (rows, starts, counts, offsets)),
                   float(sample_period_s), bool(add), out)


@dataclass(kw_only=True)
class SensorNoise:
    """White noise of the 10 kHz force sensor in three segments (approach + rise, hold +
    high fall, low fall + tail; :func:`segment_bounds`), each from its own child of the
    trial's SeedSequence and drawn in order. Segmenting lets the replication path read
    only the beginning of the rise and of the low fall and still get the full
    simulation's numbers (a generator's stream does not depend on how it is chunked)."""

    seed: int
    noise_n: float
    bounds: tuple[int, int, int]

    def __post_init__(self) -> None:
        self._rngs = [np.random.default_rng(c) for c in np.random.SeedSequence(self.seed).spawn(3)]
        self._drawn = [0, 0, 0]

    def segment(self, s: int, count: int | None = None) -> np.ndarray:
        """The next ``count`` values of segment s (all that remain by default)."""
        edges = (0, *self.bounds)
        size = edges[s + 1] - edges[s]
        count = size - self._drawn[s] if count is None else min(count, size - self._drawn[s])
        self._drawn[s] += count
        return self.noise_n * self._rngs[s].standard_normal(count)

    def full(self) -> np.ndarray:
        return np.concatenate([self.segment(s) for s in range(3)])


def sensor_reading(force_n: np.ndarray, press: PressProfile, noise_n: float, seed: int,
                   release_n: float, sample_period_s: float = SAMPLE_PERIOD_S) -> np.ndarray:
    """What the 10 kHz force sensor reports for a whole press: the force plus white noise,
    the numbers of :class:`SensorNoise` (drawn by the compiled copy of numpy's generator,
    :func:`psychoclick.seedtree.child_normals`, which is tested equal to numpy's)."""
    from psychoclick.seedtree import child_normals

    # a trace cut before the press's end (the emulator's max_samples) has the first values
    # of each segment: a generator's stream does not depend on how much of it is drawn
    edges = [min(e, force_n.size) for e in (0, *segment_bounds(press, release_n, noise_n,
                                                                sample_period_s))]
    noise = np.empty(force_n.size)
    seeds = np.array([seed], dtype=np.uint64)
    for s in range(3):
        child_normals(seeds, s, np.array([edges[s + 1] - edges[s]]), np.array([edges[s]]),
                      noise_n, noise)
    return force_n + noise
