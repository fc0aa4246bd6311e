"""The host's checks of what a device streamed in one trial (docs/wire-protocol.md, sections
5 and 6), before anything of it is recorded.

A device is untrusted input, as a USB descriptor is to a class driver: a firmware bug, a
unit error or a broken sensor must fail its trial in one line naming the value and the
rule (:class:`~psychoclick.device.ranges.DeviceDataError`), never reach trials.csv as a
``nan`` or a C1 trial answered from flags that contradict its own samples. The checks are
vectorised over the trial's records (about a millisecond for a 1.4 s press on the loaded
2-core machine, against 30-40 ms for the trial through the emulator).

* :func:`check_values`: every value finite; force, true force, velocities, voltages and
  set-points within the sensor's and the actuator's ranges;
* :func:`check_summary`: the SUMMARY against the EVENT frames, the samples received, its
  own flags and end reason;
* :func:`check_events`: the events against the force streamed, by running the threshold
  logic of section 4 again, with room for float32 rounding at a threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from psychoclick.device import wire
from psychoclick.device.ranges import DeviceDataError, effective_max_samples

#: the force sensor's range, N (a load cell far past any threshold; a reading below -10 N
#: is a sensor off its zero by 25 times the paper's f1)
FORCE_RANGE_N = (-10.0, 1000.0)
#: the emulated finger's true force, N
TRUE_FORCE_RANGE_N = (0.0, 1000.0)
#: set-points in force, m/s (CONFIGURE's range)
SETPOINT_RANGE_M_S = (-10.0, 10.0)
#: a mode's velocity is at most G V_limit (the plate driven at resonance at the voltage
#: limit, eq. 13); twice that leaves room for a plate whose gain is off its identification
VELOCITY_MARGIN = 2.0
#: float32 rounding of a voltage held at its limit by the controller
VOLTAGE_ROUNDING = 1e-6

_COMPONENTS = ("Bd", "Bq", "Ld", "Lq")
_EVENT_NAMES = {wire.EV_F1: "f1", wire.EV_F2: "f2", wire.EV_RELEASE: "release",
                wire.EV_SETPOINT_APPLIED: "setpoint_applied"}
END_REASONS = {wire.END_RELEASED: "release + tail", wire.END_MAX_SAMPLES: "max_samples",
               wire.END_ABORTED: "aborted", wire.END_PRESS_OVER: "press over"}


@dataclass(frozen=True, kw_only=True)
class StreamLimits:
    """What a trial's values are checked against: the configured voltage limit, and the
    velocity each mode can reach (None: the host knows no plate, so only finiteness)."""

    voltage_limit_v: float
    velocity_limit_m_s: tuple[float, float] | None


def stream_limits(cfg: wire.Configure, plate) -> StreamLimits:
    """The limits of a CONFIGURE's trial on a plate (``PlateParameters`` or None)."""
    vmax = cfg.voltage_limit_v
    vel = None if plate is None else tuple(VELOCITY_MARGIN * m.gain_m_s_per_v * vmax
                                           for m in plate.modes)
    return StreamLimits(voltage_limit_v=vmax, velocity_limit_m_s=vel)


def column_names(channels: int) -> list[str]:
    """The name of each record column of a channel mask (for messages)."""
    names = {wire.CH_FORCE: ["force"], wire.CH_VELOCITY: [f"U_{c}" for c in _COMPONENTS],
             wire.CH_VOLTAGE: [f"V_{c}" for c in _COMPONENTS],
             wire.CH_SETPOINT: [f"setpoint U_{c}" for c in _COMPONENTS],
             wire.CH_TRUE_FORCE: ["true_force"]}
    return [n for bit in wire.CHANNEL_WIDTHS if channels & bit for n in names[bit]]


def check_values(data: np.ndarray, channels: int, stride: int, limits: StreamLimits) -> None:
    """Every record value finite and within its channel's range (docs/wire-protocol.md
    section 5). ``data``: (records, width) float32; record i is device sample i x stride.

    One contiguous transposed copy (a channel per row) makes each rule a fast row
    operation (reductions down the interleaved columns are ten times slower); the first
    offending sample is looked for only once a rule fails."""
    if not np.isfinite(data).all():
        i, j = np.argwhere(~np.isfinite(data))[0]
        _bad(column_names(channels)[j], i * stride, data[i, j], _UNITS[_channel_of(j, channels)],
             "must be finite")
    rows = np.ascontiguousarray(data.T)
    cols = wire.channel_columns(channels)
    for bit, (lo, hi), what in ((wire.CH_FORCE, FORCE_RANGE_N, "the force sensor's range"),
                                (wire.CH_TRUE_FORCE, TRUE_FORCE_RANGE_N, "the true force's range"),
                                (wire.CH_SETPOINT, SETPOINT_RANGE_M_S, "CONFIGURE's range")):
        if bit not in cols:
            continue
        x = rows[cols[bit]]
        if x.min() < lo or x.max() > hi:
            j, i = np.argwhere((x < lo) | (x > hi))[0]
            _bad(column_names(bit)[j], i * stride, x[j, i], _UNITS[bit],
                 f"must be in [{lo:g}, {hi:g}] {_UNITS[bit]} ({what})")
    for bit, limit, rule in (
            (wire.CH_VOLTAGE, (limits.voltage_limit_v,) * 2,
             "must be at most voltage_limit_v = {:g} V (the actuator's limit)"),
            (wire.CH_VELOCITY, limits.velocity_limit_m_s,
             f"must be at most {VELOCITY_MARGIN:g} x gain x voltage_limit_v = {{:.3g}} m/s "
             f"(what the plate can reach)")):
        if bit not in cols or limit is None:
            continue
        x = rows[cols[bit]].astype(np.float64)
        for m, mode in enumerate("BL"):
            squared = x[2 * m] * x[2 * m] + x[2 * m + 1] * x[2 * m + 1]
            cap = limit[m] * (1 + VOLTAGE_ROUNDING) if bit == wire.CH_VOLTAGE else limit[m]
            if squared.max() > cap * cap:
                i = int(np.flatnonzero(squared > cap * cap)[0])
                name = f"{'voltage |V' if bit == wire.CH_VOLTAGE else 'velocity |U'}_{mode}|"
                _bad(name, i * stride, np.sqrt(squared[i]), _UNITS[bit], rule.format(limit[m]))


_UNITS = {wire.CH_FORCE: "N", wire.CH_VELOCITY: "m/s", wire.CH_VOLTAGE: "V",
          wire.CH_SETPOINT: "m/s", wire.CH_TRUE_FORCE: "N"}


def _channel_of(column: int, channels: int) -> int:
    for bit, cols in wire.channel_columns(channels).items():
        if cols.start <= column < cols.stop:
            return bit
    raise AssertionError(column)


def _bad(name: str, sample: int, value, unit: str, rule: str):
    raise DeviceDataError(f"{name} at sample {sample} is {float(value):g} {unit}: {rule}")


# ------------------------------------------------------------------------ the summary


def expected_flags(k_f1: int, k_f2: int, k_release: int) -> int:
    """SUMMARY flags of events (-1: not reached), as click.detect_events sets them: no f1
    means no_f1 and no_f2 only."""
    if k_f1 < 0:
        return 1 | 2
    return (2 if k_f2 < 0 else 0) | (4 if k_release < 0 else 0)


def check_summary(summary: wire.Summary, events: dict[int, int], received: int,
                  cfg: wire.Configure, capabilities: int) -> None:
    """The SUMMARY of a trial against what streamed: ``events`` the EVENT frames (kind ->
    sample), ``received`` the samples streamed (the next sample the stream would hold)."""
    n = summary.n_samples
    if n < 1:
        raise DeviceDataError(f"SUMMARY n_samples is {n}: a trial has at least one sample")
    if n > effective_max_samples(cfg.max_samples):
        raise DeviceDataError(f"SUMMARY n_samples is {n}: must be at most max_samples = "
                              f"{effective_max_samples(cfg.max_samples)}")
    d = cfg.decimation
    if -(-n // d) * d != received:
        must = f"{received}" if d == 1 else f"in [{received - d + 1}, {received}]"
        raise DeviceDataError(f"SUMMARY n_samples is {n}, but {received // d} record(s) of "
                              f"stride {d} arrived: n_samples must be {must}")
    ks = {wire.EV_F1: summary.k_f1, wire.EV_F2: summary.k_f2,
          wire.EV_RELEASE: summary.k_release}
    for kind, k in ks.items():
        if events.get(kind, -1) != k:
            got = events.get(kind)
            raise DeviceDataError(f"SUMMARY puts {_EVENT_NAMES[kind]} at sample {k}, its EVENT "
                                  f"frames at {'none' if got is None else got}: must agree")
        if k >= n:
            raise DeviceDataError(f"event {_EVENT_NAMES[kind]} at sample {k} lies after the "
                                  f"trial's end (n_samples = {n})")
    want = expected_flags(summary.k_f1, summary.k_f2, summary.k_release)
    if summary.flags & 7 != want:
        raise DeviceDataError(f"SUMMARY flags {summary.flags & 7:#x} contradict its events "
                              f"(k_f1 {summary.k_f1}, k_f2 {summary.k_f2}, k_release "
                              f"{summary.k_release}): must be {want:#x}")
    _check_end(summary, cfg, capabilities)
    for name in ("busy_mean_us", "busy_max_us", "late_max_us"):
        v = getattr(summary, name)
        if not (np.isfinite(v) and v >= 0):
            raise DeviceDataError(f"SUMMARY {name} is {v:g}: must be finite and >= 0")


def _check_end(s: wire.Summary, cfg: wire.Configure, capabilities: int) -> None:
    n, kr, tail = s.n_samples, s.k_release, cfg.tail_samples
    reason = END_REASONS.get(s.end_reason)
    if reason is None:
        raise DeviceDataError(f"SUMMARY end_reason is {s.end_reason}: must be 0-3")
    tail_end = kr + 1 + tail if kr >= 0 and tail != wire.NO_LIMIT else None
    if tail_end is not None and n > tail_end:
        raise DeviceDataError(f"SUMMARY n_samples is {n}: the trial ends at k_release + 1 + "
                              f"tail_samples = {tail_end}")
    if s.end_reason == wire.END_RELEASED and n != tail_end:
        raise DeviceDataError(f"SUMMARY end reason {reason} with n_samples {n}: must be "
                              f"k_release + 1 + tail_samples"
                              + ("" if tail_end is None else f" = {tail_end}")
                              + ("" if kr >= 0 else " with a release (k_release is -1)"))
    if s.end_reason == wire.END_MAX_SAMPLES and n != effective_max_samples(cfg.max_samples):
        raise DeviceDataError(f"SUMMARY end reason {reason} with n_samples {n}: must be "
                              f"max_samples = {effective_max_samples(cfg.max_samples)}")
    if s.end_reason == wire.END_ABORTED:
        raise DeviceDataError("SUMMARY end reason aborted: the device ended the trial itself "
                              "(the host sent no ABORT)")
    if s.end_reason == wire.END_PRESS_OVER and not capabilities & wire.CAP_SIMULATION:
        raise DeviceDataError("SUMMARY end reason press over from a device without capability "
                              "simulation (only an emulated press is ever over)")


# --------------------------------------------------------- the events against the force


def _ulp32(threshold: float) -> float:
    """One float32 step at a threshold: a reading that close may count either way (the
    device compares its own numbers, then rounds them to float32 for the wire)."""
    return float(np.spacing(np.float32(abs(threshold))))


def _run_ends(mask: np.ndarray, d: int) -> np.ndarray:
    """ends[k]: mask[k - d + 1 .. k] all True."""
    ends = np.zeros(mask.size, dtype=bool)
    if d <= mask.size:
        c = np.concatenate(([0], np.cumsum(mask, dtype=np.int64)))
        ends[d - 1:] = (c[d:] - c[:-d]) == d
    return ends


def _first_run(mask: np.ndarray, start: int, d: int, stop: int | None = None) -> int:
    """The last sample of the first run of d Trues whose samples are all >= start (and
    that ends before ``stop``), as click.detect_events counts; -1 if none."""
    hit = np.flatnonzero(_run_ends(mask[start:stop], d))
    return int(hit[0]) + start if hit.size else -1


def _reproducible(k: int, certain: np.ndarray, possible: np.ndarray, start: int, d: int) -> bool:
    """Is there a reading of the samples, each between ``certain`` and ``possible`` (past
    the threshold for sure / within rounding of it), whose first run from ``start`` ends at
    k (k = -1: none)? The least such reading is ``certain`` plus the run itself."""
    if k < 0:
        return _first_run(certain, start, d) < 0
    if k - d + 1 < start or not possible[k - d + 1:k + 1].all():
        return False
    m = certain[:k + 1].copy()
    m[k - d + 1:] = True
    return _first_run(m, start, d) == k


def check_events(force_n: np.ndarray, k_f1: int, k_f2: int, k_release: int, *, f1_n: float,
                 f2_n: float, release_n: float, debounce: int) -> None:
    """The device's events (-1: not reached) are those of section 4's threshold logic on
    the force it streamed (one float32 step of room at each threshold), else a
    DeviceDataError naming the first event that no reading of the samples gives, and where
    the host finds it."""
    x, d = force_n, debounce
    e1, e2, er = _ulp32(f1_n), _ulp32(f2_n), _ulp32(release_n)
    c1, p1 = x > f1_n + e1, x > f1_n - e1
    c2, p2 = x > f2_n + e2, x > f2_n - e2
    cr, pr = x < release_n - er, x < release_n + er
    if not _reproducible(k_f1, c1, p1, 0, d):
        _disagree("f1", k_f1, _first_run(x > f1_n, 0, d), f"crosses f1_n = {f1_n:g} N", d)
    if k_f1 < 0:
        for name, k in (("f2", k_f2), ("release", k_release)):
            if k >= 0:
                raise DeviceDataError(f"event {name} at sample {k} without f1")
        return
    if k_f2 >= 0:
        # f2 from f1 on, and no release before it (which would have ended the press)
        ok = (_reproducible(k_f2, c2, p2, k_f1, d)
              and _first_run(cr, k_f1 + 1, d, stop=k_f2 + 1) < 0)
    elif k_release >= 0:
        # no f2 before the release: f2 never crossed, or only after the release
        ok = _first_run(c2, k_f1, d, stop=k_release + 1) < 0
    else:
        ok = _first_run(c2, k_f1, d) < 0
    if not ok:
        mine = _first_run(x > f2_n, k_f1, d)
        if 0 <= _first_run(x < release_n, k_f1 + 1, d) < mine:
            mine = -1  # released first
        _disagree("f2", k_f2, mine, f"crosses f2_n = {f2_n:g} N", d)
    start = (k_f2 if k_f2 >= 0 else k_f1) + 1
    if not _reproducible(k_release, cr, pr, start, d):
        _disagree("release", k_release, _first_run(x < release_n, start, d),
                  f"falls below release_n = {release_n:g} N", d)


def _disagree(name: str, k: int, mine: int, rule: str, d: int):
    said = f"event {name} at sample {k}" if k >= 0 else f"no event {name}"
    where = f"at sample {mine}" if mine >= 0 else "nowhere"
    raise DeviceDataError(f"{said} disagrees with the force streamed, which {rule} for {d} "
                          f"readings {where}")
