"""Which samples of a trial go into the recording (psychoclick.viewer.decimation)."""

from __future__ import annotations

import numpy as np
import pytest

from psychoclick.viewer.decimation import (
    RecordingOptions,
    change_points,
    changed_rows,
    decimate,
    kept_samples,
    transient_starts,
    window_mask,
)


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


def test_transients_are_setpoint_and_state_changes_and_events() -> None:
    setpoints = np.zeros((10, 2))
    setpoints[4:, 0] = 1.0
    state = np.zeros(10, dtype=np.int8)
    state[7:] = 1
    # Event rows outside the trace are dropped; a duplicate of a change counts once.
    starts = transient_starts(setpoints, state, [2, 4, 10, -1])
    assert starts.tolist() == [2, 4, 7]


def test_changed_rows_is_a_change_of_any_column() -> None:
    rng = np.random.default_rng(5)
    # piecewise constant, with a sign flip through -0.3 and a -0.0 == 0.0 (no change)
    values = rng.choice([0.0, 0.3, -0.3], size=(500, 4)).repeat(7, axis=0).astype(np.float32)
    values[10:20, 2] = -0.0
    want = np.any(np.diff(values, axis=0) != 0.0, axis=1)
    np.testing.assert_array_equal(changed_rows(values), want)
    assert changed_rows(values[:1]).shape == (0,) and changed_rows(values[:0]).shape == (0,)
    state = np.zeros(len(values), dtype=np.int8)
    assert transient_starts(values, state).tolist() == (np.flatnonzero(want) + 1).tolist()


def test_kept_samples_of_one_trial() -> None:
    """10 kHz, a set-point step at 5 ms and f2 at 20 ms, with 1 ms windows."""
    n = 400
    t_s = np.arange(n) * 1e-4
    setpoints = np.zeros((n, 4))
    setpoints[50:, 1] = 0.3
    state = np.zeros(n, dtype=np.int8)
    options = RecordingOptions(
        base_period_s=0.01,
        transient_before_s=0.0002,
        transient_after_s=0.0005,
        spatial_transient_period_s=0.0002,
        spatial_period_s=0.02,
    )
    kept = kept_samples(t_s, setpoints, state, [0.02, float("nan")], options)
    windows = [*range(48, 56), *range(198, 206)]
    assert kept.dense.tolist() == sorted({0, 100, 300, *windows, 200, 399})
    assert kept.sparse.tolist() == [0, 48, 50, 52, 54, 198, 200, 202, 204, 399]
    assert kept.steps.tolist() == [0, 50, 399]


@pytest.mark.parametrize(
    ("name", "value"),
    [("base_period_s", -1e-3), ("transient_after_s", float("nan")), ("ellipse_segments", 4)],
)
def test_options_name_the_field(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"'{name}' must be"):
        RecordingOptions(**{name: value})
