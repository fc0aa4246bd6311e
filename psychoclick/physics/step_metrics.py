"""Step-response figures of merit, as reported for the paper's Figs. 6, 8, 9 and 11.

Definitions (used by ``psychoclick control`` and its tests):

* step size S: the largest change of a mode's target vector |dU| at the step, in m/s;
* settling time: for every (d,q) component of the modes considered, the time after the step
  from which |u - target| stays within 5 % of S for good; the crossing is interpolated
  linearly between samples. The figure is that of the slowest component;
* overshoot: how far a component whose target changed goes past its final target, in the
  direction of the change, in % of that component's change (0 if never past);
* steady-state error: |U - U_target| of each driven mode's vector over the last 10 % of the
  window, in % of |U_target|, worst mode;
* peak / steady voltage: the magnitude of the slowest component's mode's (d,q) voltage
  vector, its maximum after the step and its mean over the last 10 %.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

BAND = 0.05


@dataclass(frozen=True, kw_only=True)
class StepMetrics:
    settling_time_s: float
    overshoot_pct: float
    steady_state_error_pct: float
    peak_voltage_v: float
    steady_voltage_v: float
    slowest_component: str
    settling_time_by_component_s: dict[str, float]

    def to_dict(self) -> dict:
        """The issue's M keys, then the per-component settling times."""
        return asdict(self)


def _settling_after(t: np.ndarray, err: np.ndarray, tol: float, t_step: float) -> float:
    """Time after t_step from which |err| <= tol (linear interpolation at the last exit)."""
    after = t >= t_step
    tt, ee = t[after], np.abs(err[after])
    outside = np.flatnonzero(ee > tol)
    if outside.size == 0:
        return 0.0
    i = outside[-1]
    if i == ee.size - 1:
        return float("inf")
    # crossing between sample i (outside) and i+1 (inside)
    frac = (ee[i] - tol) / (ee[i] - ee[i + 1])
    return float(tt[i] + frac * (tt[i + 1] - tt[i]) - t_step)


def step_metrics(
    t_s: np.ndarray,
    u: np.ndarray,
    target: np.ndarray,
    v: np.ndarray,
    *,
    t_step_s: float,
    modes: tuple[int, ...] = (0, 1),
    names: tuple[str, ...] = ("bd", "bq", "ld", "lq"),
) -> StepMetrics:
    """Metrics of one trial. u, target, v: (T, 4) arrays; modes: 0 bending, 1 longitudinal."""
    k0 = int(np.searchsorted(t_s, t_step_s))
    before = target[max(k0 - 1, 0)]
    after = target[-1]
    step = max(float(np.hypot(*(after - before)[2 * m: 2 * m + 2])) for m in modes)
    if step == 0:
        raise ValueError("step_metrics needs a step in the target (got none)")
    tol = BAND * step
    comps = [c for m in modes for c in (2 * m, 2 * m + 1)]
    settle = {c: _settling_after(t_s, u[:, c] - target[:, c], tol, t_step_s) for c in comps}
    slowest = max(settle, key=settle.get)
    overshoots = []
    for c in comps:
        change = after[c] - before[c]
        if abs(change) > 1e-12:
            past = np.sign(change) * (u[k0:, c] - after[c])
            overshoots.append(max(0.0, float(past.max())) / abs(change) * 100)
    tail = slice(int(0.9 * len(t_s)), None)
    sse = 0.0
    for m in modes:
        ref = after[2 * m: 2 * m + 2]
        if np.hypot(*ref) > 0:
            mean = u[tail, 2 * m: 2 * m + 2].mean(axis=0)
            sse = max(sse, float(np.hypot(*(mean - ref)) / np.hypot(*ref) * 100))
    m_slow = slowest // 2
    vmag = np.hypot(v[:, 2 * m_slow], v[:, 2 * m_slow + 1])
    return StepMetrics(
        settling_time_s=settle[slowest],
        overshoot_pct=max(overshoots, default=0.0),
        steady_state_error_pct=sse,
        peak_voltage_v=float(vmag[k0:].max()),
        steady_voltage_v=float(vmag[tail].mean()),
        slowest_component=names[slowest],
        settling_time_by_component_s={names[c]: s for c, s in settle.items()},
    )
