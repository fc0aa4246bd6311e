"""Which samples of a trial's 10 kHz trace go into the recording.

Why not all of 10 kHz
---------------------
A Rerun row costs about 36 bytes of row id, list offsets and the two timestamps on top of
8 bytes per float64 value, per entity, and noisy floats do not compress: the measured
signals at 10 kHz make ~2 MB per one-second trial (~600 MB per 300 trials, measured with
``benchmarks/recording.py --full-rate``) against a budget of ~80 MB. 10 kHz only adds
information during the control transients (2-6 ms after a set-point step, where the
voltage spikes) and the plots are a few hundred pixels wide, so (`RecordingOptions`):

* scalar traces: every sample within ``[-transient_before_s, +transient_after_s]`` of each
  transient (a set-point change or a state change, i.e. f1, f2, release), every
  ``base_period_s`` (5 ms) elsewhere, plus the last sample. Logged values are the parquet
  values at those samples, unchanged.
* set-points: only the samples where they change (plus the first and last), drawn with
  step interpolation: this reproduces the 10 kHz step signal exactly.
* (d,q) arrows and particle path: every ``spatial_transient_period_s`` (1 ms) within the
  transient windows, every ``spatial_period_s`` (20 ms) elsewhere, where they do not move.
* f1 / f2: two points per trial (constant lines).

The full-rate window after a transient (13 ms) covers the slowest closed-loop response
the shipped protocols run: the paper's PI off resonance settles its cross-coupled
component in 12.5 ms (Fig. 9). With these defaults the paper study's 330 trials make a
28 MB recording (31 MB with the former 2.5 ms base period and 10 ms window, which the
issue-15 budget of 30 MB did not allow); ``benchmarks/recording.py`` measures it. ``RecordingOptions(base_period_s=0)`` logs the
scalar traces at full rate (~9x larger).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from psychoclick.errors import ParameterError


@dataclass(frozen=True, kw_only=True)
class RecordingOptions:
    """What of the 10 kHz traces goes into the recording (see the module docstring).

    Attributes:
        base_period_s: period of the scalar traces outside transients, s; 0 = every sample.
        transient_before_s: full-rate window before a transient, s.
        transient_after_s: full-rate window after a transient, s (covers the 2-12.5 ms
            closed-loop responses and their voltage spikes).
        spatial_transient_period_s: period of arrows and particle paths in the windows, s.
        spatial_period_s: period of arrows and particle paths elsewhere, s.
        ellipse_segments: segments of the particle path over one carrier cycle.
    """

    base_period_s: float = 0.005
    transient_before_s: float = 0.001
    transient_after_s: float = 0.013
    spatial_transient_period_s: float = 0.001
    spatial_period_s: float = 0.020
    ellipse_segments: int = 32

    def __post_init__(self) -> None:
        for name in ("base_period_s", "transient_before_s", "transient_after_s"):
            value = getattr(self, name)
            if not value >= 0.0:
                raise ParameterError(f"'{name}' must be >= 0 (got {name}={value})")
        for name in ("spatial_transient_period_s", "spatial_period_s"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ParameterError(f"'{name}' must be > 0 (got {name}={value})")
        if self.ellipse_segments < 8:
            raise ParameterError(
                f"'ellipse_segments' must be >= 8 (got ellipse_segments={self.ellipse_segments})"
            )


@dataclass(frozen=True, kw_only=True)
class KeptSamples:
    """Sample indices of one trial kept in the recording (see the module docstring).

    Attributes:
        dense: the scalar traces' samples (full rate in the transient windows).
        sparse: the samples of the (d,q) arrows and the particle path.
        steps: the set-points' change points (with the first and the last sample).
    """

    dense: np.ndarray
    sparse: np.ndarray
    steps: np.ndarray


def kept_samples(
    t_s: np.ndarray,
    setpoints: np.ndarray,
    state: np.ndarray,
    event_times_s: Iterable[float],
    options: RecordingOptions,
) -> KeptSamples:
    """The samples of one trial that go into the recording.

    Args:
        t_s: (n,) sample times of the trial, s, increasing (n >= 1).
        setpoints: (n, 4) set-points.
        state: (n,) click state.
        event_times_s: times of f1, f2 and the release from trials.csv, s (NaN if never).
        options: the periods and windows.
    """
    n = len(t_s)
    period = float(np.median(np.diff(t_s))) if n > 1 else 1e-4

    def samples(seconds: float) -> int:
        return max(int(round(seconds / period)), 0)

    event_rows = [int(np.searchsorted(t_s, t)) for t in event_times_s if math.isfinite(t)]
    changed = changed_rows(setpoints)
    starts = transient_starts(setpoints, state, event_rows, changed)
    in_window = window_mask(
        n, starts, samples(options.transient_before_s), samples(options.transient_after_s)
    )
    return KeptSamples(
        dense=decimate(n, in_window, 1, max(samples(options.base_period_s), 1)),
        sparse=decimate(
            n,
            in_window,
            max(samples(options.spatial_transient_period_s), 1),
            max(samples(options.spatial_period_s), 1),
        ),
        steps=change_points(setpoints, changed),
    )


def changed_rows(values: np.ndarray) -> np.ndarray:
    """(n - 1,) bool: row k + 1 differs from row k in some column of ``values`` (n, k).

    Column by column on contiguous slices: a third of the time of ``np.diff`` over the
    rows, and the recording asks it of every trial's set-points."""
    values = np.asarray(values)
    out = np.zeros(max(len(values) - 1, 0), dtype=bool)
    for j in range(values.shape[1]):
        column = values[:, j]
        out |= column[1:] != column[:-1]
    return out


def transient_starts(
    setpoints: np.ndarray, state: np.ndarray, event_rows: Sequence[int] = (),
    changed: np.ndarray | None = None,
) -> np.ndarray:
    """Sample indices where a transient starts: a set-point or state change, or an event.

    Args:
        setpoints: (n, k) set-points of one trial.
        state: (n,) click state of one trial.
        event_rows: further sample indices (events of the trials table).
        changed: ``changed_rows(setpoints)``, if already computed.
    """
    if changed is None:
        changed = changed_rows(setpoints)
    changed = changed | (np.diff(state) != 0)
    starts = np.flatnonzero(changed) + 1
    n = len(state)
    extra = np.asarray([r for r in event_rows if 0 <= r < n], dtype=np.int64)
    return np.unique(np.concatenate([starts, extra]))


def window_mask(n: int, starts: np.ndarray, before: int, after: int) -> np.ndarray:
    """Boolean mask of the samples within ``[start - before, start + after]`` of any start."""
    # Difference array: +1 where a window opens, -1 after it closes; the cumulative sum is
    # the number of open windows (an O(n) union of possibly overlapping windows).
    edges = np.zeros(n + 1, dtype=np.int64)
    np.add.at(edges, np.clip(starts - before, 0, n), 1)
    np.add.at(edges, np.clip(starts + after + 1, 0, n), -1)
    return np.cumsum(edges[:n]) > 0


def decimate(n: int, in_window: np.ndarray, window_every: int, every: int) -> np.ndarray:
    """Indices kept: every ``window_every``-th sample in windows, every ``every``-th elsewhere.

    The last sample is always kept, so that a decimated trace ends where the trace ends.
    """
    # strided writes instead of k % every over the whole trace: same indices, no modulo
    keep = np.zeros(n, dtype=bool)
    keep[::every] = True
    on_grid = np.zeros(n, dtype=bool)
    on_grid[::window_every] = True
    keep |= in_window & on_grid
    if n:
        keep[-1] = True
    return np.flatnonzero(keep)


def change_points(values: np.ndarray, changed: np.ndarray | None = None) -> np.ndarray:
    """Indices of the first sample, every change of any column, and the last sample.

    Drawn with step interpolation (hold until the next point) these reproduce a
    piecewise-constant signal sample for sample. ``changed``: ``changed_rows(values)``,
    if already computed.
    """
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    changed = np.flatnonzero(changed_rows(values) if changed is None else changed) + 1
    return np.unique(np.concatenate([[0], changed, [n - 1]]))
