"""The range of every field a device accepts (docs/wire-protocol.md, section 4), in one place.

The emulator answers a CONFIGURE, SIM_TRIAL or SETPOINT outside these ranges with ERROR
``bad_value`` (a :class:`~psychoclick.errors.ParameterError`) or, for a valid value this
device cannot run, ``unsupported`` (:class:`Unsupported`); the host checks its own commands
against the same functions before it sends them, so a trial a protocol allows is never
refused by a device that follows the document. A firmware implements the same table.

Messages have the attrs shape: ``'f1_n' must be in (0, 100] N (got f1_n=nan)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from psychoclick.device.wire import (
    AT_F1,
    CAP_OPEN_LOOP,
    CAP_SETPOINT_CHANNEL,
    CAP_SIMULATION,
    CH_FORCE,
    CH_SETPOINT,
    CH_TRUE_FORCE,
    CHANNEL_WIDTHS,
    DEVICE_MAX_SAMPLES,
    FLAG_OPEN_LOOP,
    NEVER,
    NO_LIMIT,
)
from psychoclick.errors import DeviceError, ParameterError

#: the largest inversion delay, 10 s at 10 kHz (a protocol's inversion_delay_s <= 10 s)
MAX_INVERSION_DELAY_SAMPLES = 100_000
#: controller_flags bits 0-4 (decoupling, load compensation, computation delay,
#: anti-windup, open loop) and channels bits 0-4 (force, velocity, voltage, setpoint,
#: true force)
KNOWN_CONTROLLER_FLAGS = 0x1F
KNOWN_CHANNELS = sum(CHANNEL_WIDTHS)


class Unsupported(ParameterError):
    """A valid value that this device cannot run (ERROR unsupported)."""


class DeviceDataError(DeviceError):
    """The device sent something that breaks a rule of docs/wire-protocol.md: a value out
    of its range, a stream whose events are not those of its samples, a summary that
    contradicts them (:mod:`psychoclick.device.stream_checks`). The trial fails, nothing
    of it is recorded, and a session's resume runs it again."""


@dataclass(frozen=True)
class Range:
    """A closed or half-open interval of finite numbers, with its unit for messages."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return above and below

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                f"{')' if self.hi_open else ']'}{unit}")


#: CONFIGURE's f64 fields with a fixed range (the others depend on other fields or the plate)
CONFIGURE_RANGES: dict[str, Range] = {
    "f1_n": Range(0.0, 100.0, "N", lo_open=True),
    **{f"u_{c}_m_s": Range(-10.0, 10.0, "m/s") for c in ("bd", "bq", "ld", "lq")},
    "response_time_s": Range(0.0, 1.0, "s", lo_open=True),  # and >= 2 sample periods
    "voltage_limit_v": Range(0.0, 1000.0, "V", lo_open=True),
    "finger_bending_n_s_m_at_1n": Range(0.0, 1000.0, "N s/m"),
    "finger_longitudinal_n_s_m_at_1n": Range(0.0, 1000.0, "N s/m"),
    "finger_force_exponent": Range(0.0, 2.0, lo_open=True),
}
SETPOINT_RANGE = Range(-10.0, 10.0, "m/s")
#: SIM_TRIAL's press: finite, and bounded only so that the emulator's arithmetic is (it
#: simulates at most max_samples of any press); the peak at half the force sensor's range
SIM_TRIAL_RANGES: dict[str, Range] = {
    "peak_force_n": Range(0.0, 500.0, "N", lo_open=True),
    "press_rate_n_s": Range(1e-3, 1e6, "N/s"),
    "hold_s": Range(0.0, 3600.0, "s"),
    "release_rate_n_s": Range(1e-3, 1e6, "N/s"),
}


def _fail(name: str, rule: str, value, cls: type[ParameterError] = ParameterError, *,
          got: str = ""):
    raise cls(f"'{name}' must be {rule} (got {got or f'{name}={value!r}'})")


def _in(msg, name: str, r: Range) -> None:
    v = getattr(msg, name)
    if v not in r:
        _fail(name, f"in {r}", v)


def _ints(msg, name: str, lo: int, hi: int, *, no_limit: bool = False) -> None:
    v = getattr(msg, name)
    if not (lo <= v <= hi or (no_limit and v == NO_LIMIT)):
        extra = " or 0xFFFFFFFF (no limit)" if no_limit else ""
        _fail(name, f"in [{lo}, {hi}]{extra}", v)


def check_configure(cfg, *, band_hz: tuple[float, float], sample_rate_hz: int,
                    capabilities: int) -> None:
    """A CONFIGURE (``wire.Configure``) within docs/wire-protocol.md's ranges: ParameterError
    (ERROR bad_value) naming the first field out of its range, Unsupported for a value that
    needs a capability the device lacks. ``band_hz``: the device's plate's drive band."""
    for name, r in CONFIGURE_RANGES.items():
        _in(cfg, name, r)
    if not (math.isfinite(cfg.f2_n) and cfg.f1_n < cfg.f2_n <= 100.0):
        _fail("f2_n", "in ('f1_n', 100] N", None, got=f"f1_n={cfg.f1_n!r}, f2_n={cfg.f2_n!r}")
    if not (math.isfinite(cfg.release_n) and 0.0 <= cfg.release_n < cfg.f1_n):
        _fail("release_n", "in [0, 'f1_n') N", None,
              got=f"f1_n={cfg.f1_n!r}, release_n={cfg.release_n!r}")
    lo, hi = band_hz
    if not (math.isfinite(cfg.drive_frequency_hz) and lo <= cfg.drive_frequency_hz <= hi):
        _fail("drive_frequency_hz", f"in the plate's band [{lo:.2f}, {hi:.2f}] Hz",
              cfg.drive_frequency_hz)
    if not cfg.response_time_s >= 2.0 / sample_rate_hz:
        _fail("response_time_s", f"at least two sample periods ({2.0 / sample_rate_hz:g} s)",
              cfg.response_time_s)
    _ints(cfg, "inversion_delay_samples", 0, MAX_INVERSION_DELAY_SAMPLES)
    _ints(cfg, "tail_samples", 0, DEVICE_MAX_SAMPLES, no_limit=True)
    _ints(cfg, "max_samples", 1, DEVICE_MAX_SAMPLES, no_limit=True)
    for name in ("bending_on", "longitudinal_on", "invert_bending_at"):
        _ints(cfg, name, AT_F1, NEVER)
    if cfg.invert_bending_at != NEVER and not cfg.bending_on < cfg.invert_bending_at:
        # only a mode switched on by an earlier event can be inverted (trial_spec.Condition)
        _fail("invert_bending_at", "2 (never), or 1 (f2) after 'bending_on' 0 (f1)", None,
              got=f"bending_on={cfg.bending_on}, invert_bending_at={cfg.invert_bending_at}")
    _ints(cfg, "debounce_samples", 1, 255)
    _ints(cfg, "decimation", 1, 1000)
    _ints(cfg, "samples_per_frame", 1, 0xFFFF)
    # unknown bits are refused, not ignored: a session must not record a controller or a
    # stream the device did not run
    if cfg.controller_flags & ~KNOWN_CONTROLLER_FLAGS:
        _fail("controller_flags", "bits 0-4 only", None,
              got=f"controller_flags={cfg.controller_flags:#04x}")
    if cfg.channels & ~KNOWN_CHANNELS or not cfg.channels & CH_FORCE:
        _fail("channels", "bits 0-4 only, bit 0 (force) set", None,
              got=f"channels={cfg.channels:#06x}")
    needs = ((cfg.controller_flags & FLAG_OPEN_LOOP, CAP_OPEN_LOOP, "controller_flags",
              "open loop (bit 4) with capability open_loop"),
             (cfg.channels & CH_SETPOINT, CAP_SETPOINT_CHANNEL, "channels",
              "the setpoint channel (bit 3) with capability setpoint_channel"),
             (cfg.channels & CH_TRUE_FORCE, CAP_SIMULATION, "channels",
              "the true_force channel (bit 4) with capability simulation"))
    for used, cap, name, rule in needs:
        if used and not capabilities & cap:
            _fail(name, rule, None, Unsupported, got=f"{name}={getattr(cfg, name):#x}")


def check_setpoint(sp) -> None:
    """A SETPOINT (``wire.Setpoint``): each component finite, in [-10, 10] m/s."""
    for c in ("bd", "bq", "ld", "lq"):
        _in(sp, f"u_{c}_m_s", SETPOINT_RANGE)


def check_sim_trial(sim) -> None:
    """A SIM_TRIAL (``wire.SimTrial``): the press finite and bounded, fidelity 0 or 1."""
    for name, r in SIM_TRIAL_RANGES.items():
        _in(sim, name, r)
    if sim.fidelity not in (0, 1):
        _fail("fidelity", "0 (averaged) or 1 (carrier)", sim.fidelity)


def effective_max_samples(max_samples: int) -> int:
    """The samples a trial of this CONFIGURE ``max_samples`` may have at most."""
    return DEVICE_MAX_SAMPLES if max_samples == NO_LIMIT else min(max_samples,
                                                                  DEVICE_MAX_SAMPLES)
