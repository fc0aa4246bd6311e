"""The conformance check a lab runs on its backend: :func:`check_backend`.

Like Gymnasium's ``utils.env_checker.check_env``, which a third party runs on its own
environment, :func:`check_backend` exercises the contract of
:class:`~psychoclick.device.backend.DeviceBackend` that a session relies on, on the backend
itself (a hardware backend runs real trials: press the plate for each, six without
``reproducible``, twelve with it):

* **members**: every member of the Protocol, with its type (``name`` a non-empty string,
  ``reproducible`` a bool, ``sample_period_s`` a number > 0, ``max_batch`` an int >= 1);
* **reset** with a seed, which returns None;
* **run_trial**: a frozen :class:`~psychoclick.device.backend.TrialResult` for the spec and
  seed asked, its traces of one length (float32 measured traces; set-points (T, 4)), finite;
  its events at samples of the trace, in the order f1, f2, release, with the flags they
  imply, and those the threshold logic finds in the force it recorded (one float32 step of
  room at each threshold, as the wire protocol's host allows); its state, friction,
  tangential force and features those :func:`~psychoclick.device.backend.trial_result`
  derives from its traces (the one feature path, so that the features can be recomputed
  from the record); a trial run without a seed gets one in [0, 2^64);
* **run_batch**: one result per trial, in order, each for its spec and seed; three
  sequences of different lengths are a DeviceError;
* **reproducible**, if claimed: the same spec, press and seed give the same trial (every
  trace, event and feature), a batch equals its trials one at a time, and the seeds a
  reset's seed draws repeat after the same reset;
* **close**: a closed backend refuses a trial with a DeviceError, ``reset`` reopens it,
  and the context manager returns the backend and closes it;
* **errors**: every failure is a :class:`~psychoclick.errors.DeviceError`; anything else a
  backend raises is reported as such.

It returns a :class:`BackendReport` when the backend conforms and otherwise raises
:class:`BackendCheckError` (a DeviceError), whose message lists every failed check on one
line and whose ``problems`` holds them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from psychoclick.device import click
from psychoclick.device.backend import (
    TrialResult,
    missing_members,
    result_problems,
)
from psychoclick.device.press_model import PressProfile
from psychoclick.device.tactile import TactileModel, features, recorded_traces
from psychoclick.device.trial_spec import C0, C1, C2, TrialSpec
from psychoclick.errors import DeviceError

#: the press the check asks for (a simulated finger; hardware measures the real one): it
#: crosses f1 and f2 and releases
PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)


class BackendCheckError(DeviceError):
    """A backend fails :func:`check_backend`; ``problems`` lists every failed check."""

    def __init__(self, message: str, problems: list[str]):
        super().__init__(message)
        self.problems = list(problems)


@dataclass(frozen=True, kw_only=True)
class BackendReport:
    """What :func:`check_backend` checked on a backend that conforms."""

    name: str
    reproducible: bool
    #: the checks that ran, in order
    checks: tuple[str, ...]
    #: trials the check ran on the device (a press each, on hardware)
    trials: int


@dataclass
class _Checker:
    backend: object
    spec: TrialSpec
    press: PressProfile
    tactile: TactileModel
    problems: list[str] = field(default_factory=list)
    checks: list[str] = field(default_factory=list)
    trials: int = 0

    def fail(self, check: str, text: str) -> None:
        self.problems.append(f"{check}: {text}")

    def call(self, check: str, method: str, *args, **kwargs):
        """``backend.method(...)``; (True, value), or (False, exception) after reporting an
        exception that is not a DeviceError."""
        try:
            return True, getattr(self.backend, method)(*args, **kwargs)
        except DeviceError as exc:
            return False, exc
        except Exception as exc:
            self.fail(check, f"{method} raised {type(exc).__name__} ({exc}): a backend "
                             f"reports its failures as DeviceError")
            return False, exc

    def trial(self, check: str, spec: TrialSpec, seed: int | None) -> TrialResult | None:
        self.trials += 1
        ok, r = self.call(check, "run_trial", spec, self.press, seed=seed)
        if not ok:
            if isinstance(r, DeviceError):
                self.fail(check, f"run_trial failed: {r}")
            return None
        return self.result(check, r, spec, seed)

    def result(self, check: str, r, spec: TrialSpec, seed: int | None) -> TrialResult | None:
        """``r`` if it is a valid result for (spec, seed), else None (its problems reported)."""
        problems = result_problems(r, spec, seed)
        if not problems:
            problems = _trace_problems(r) or _event_problems(r, self.backend) \
                or _derived_problems(r, self.tactile)
        for p in problems:
            self.fail(check, p)
        return None if problems else r


def check_backend(backend, *, spec: TrialSpec | None = None, press: PressProfile | None = None,
                  seed: int = 0, tactile: TactileModel | None = None) -> BackendReport:
    """Check that ``backend`` keeps the device contract a session relies on (module
    docstring). ``spec``: the trial to run (default C1 of the paper: its C0, C1 and C2 make
    the batch); ``press``: the simulated finger's press; ``seed``: the first of the seeds
    used; ``tactile``: the tactile model of the backend's features (the default's).
    Returns a :class:`BackendReport`; raises :class:`BackendCheckError` listing every
    failed check. The backend is left closed."""
    spec = spec or TrialSpec(condition=C1)
    c = _Checker(backend=backend, spec=spec, press=press or PRESS,
                 tactile=tactile or TactileModel())
    name = getattr(backend, "name", type(backend).__name__)
    missing = missing_members(backend)
    c.checks.append("members")
    if missing:
        c.fail("members", f"lacks {', '.join(missing)} (derive it from "
                          f"psychoclick.device.backend.BackendBase)")
        return _report(c, name)
    _members(c)
    if c.problems:
        return _report(c, name)
    c.checks.append("reset")
    ok, value = c.call("reset", "reset", seed=seed)
    if not ok:
        if isinstance(value, DeviceError):
            c.fail("reset", f"reset(seed={seed}) failed: {value}")
        return _report(c, name)
    if value is not None:
        c.fail("reset", f"reset returned {value!r}: must return None")
    c.checks.append("run_trial")
    first = c.trial("run_trial", spec, seed + 1)
    if first is None:
        return _report(c, name)
    unseeded = c.trial("run_trial", spec, None)
    if unseeded is not None and not (isinstance(unseeded.seed, int)
                                     and 0 <= unseeded.seed < 2**64):
        c.fail("run_trial", f"a trial run without a seed has seed {unseeded.seed!r}: must be "
                            f"an int in [0, 2^64)")
    try:
        first.seed = -1  # a frozen result refuses it
        c.fail("run_trial", "the result can be changed: TrialResult is frozen")
    except AttributeError:
        pass
    batch = _batch(c, seed)
    if backend.reproducible:
        _reproducible(c, first, batch, seed)
    _close(c, seed)
    return _report(c, name)


def _members(c: _Checker) -> None:
    b = c.backend
    if not isinstance(b.name, str) or not b.name:
        c.fail("members", f"name is {b.name!r}: must be a non-empty string")
    if not isinstance(b.reproducible, bool | np.bool_):
        c.fail("members", f"reproducible is {b.reproducible!r}: must be True or False")
    period = b.sample_period_s
    if isinstance(period, bool) or not isinstance(period, float | int) or not (
            math.isfinite(period) and period > 0):
        c.fail("members", f"sample_period_s is {period!r}: must be a number > 0 (s)")
    mb = b.max_batch
    if isinstance(mb, bool) or not isinstance(mb, int | np.integer) or mb < 1:
        c.fail("members", f"max_batch is {mb!r}: must be an integer >= 1")


def _batch(c: _Checker, seed: int) -> list[TrialResult] | None:
    c.checks.append("run_batch")
    specs = [replace(c.spec, condition=cond) for cond in (C0, C1, C2)]
    seeds = [seed + 2, seed + 3, seed + 4]
    c.trials += len(specs)
    ok, out = c.call("run_batch", "run_batch", specs, [c.press] * len(specs), seeds)
    batch = None
    if not ok:
        if isinstance(out, DeviceError):
            c.fail("run_batch", f"run_batch failed: {out}")
    elif not isinstance(out, list | tuple) or len(out) != len(specs):
        c.fail("run_batch", f"run_batch of {len(specs)} trials returned "
                            f"{len(out) if isinstance(out, list | tuple) else type(out).__name__}"
                            f": must be a list of one TrialResult per trial, in order")
    else:
        got = [c.result("run_batch", r, s, d) for r, s, d in zip(out, specs, seeds, strict=True)]
        batch = got if all(r is not None for r in got) else None
    ok, err = c.call("run_batch", "run_batch", specs, [c.press], [seed])
    if ok:
        c.trials += len(specs)
        c.fail("run_batch", "run_batch of 3 specs, 1 press and 1 seed ran: it must raise "
                            "DeviceError")
    return batch


def _reproducible(c: _Checker, first: TrialResult, batch, seed: int) -> None:
    """The claims of ``reproducible``: the same trial from the same spec, press and seed."""
    c.checks.append("reproducible")
    again = c.trial("reproducible", c.spec, seed + 1)
    if again is not None and not again.equals(first):
        c.fail("reproducible", f"two trials of one spec, press and seed ({seed + 1}) differ "
                               f"({_difference(first, again)})")
    if batch is not None:
        for r in batch:
            one = c.trial("reproducible", r.spec, r.seed)
            if one is not None and not one.equals(r):
                c.fail("reproducible", f"run_batch's trial of seed {r.seed} differs from "
                                       f"run_trial's ({_difference(r, one)})")
    drawn = []
    for _ in range(2):
        ok, _ = c.call("reproducible", "reset", seed=seed + 5)
        drawn.append(c.trial("reproducible", c.spec, None) if ok else None)
    if all(r is not None for r in drawn) and not drawn[0].equals(drawn[1]):
        c.fail("reproducible", f"after reset(seed={seed + 5}) the trials run without a seed "
                               f"differ (seeds {drawn[0].seed} and {drawn[1].seed})")


def _close(c: _Checker, seed: int) -> None:
    c.checks.append("close")
    b = c.backend
    ok, _ = c.call("close", "close")
    if ok:
        ok, r = c.call("close", "run_trial", c.spec, c.press, seed=seed + 1)
        if ok:
            c.trials += 1
            c.fail("close", "a closed backend ran a trial: it must raise DeviceError")
    ok, err = c.call("close", "reset", seed=seed)
    if not ok:
        if isinstance(err, DeviceError):
            c.fail("close", f"reset after close failed: {err}")
        return
    c.trial("close", c.spec, seed + 1)  # reopened
    c.checks.append("context manager")
    ok, entered = c.call("context manager", "__enter__")
    if ok and entered is not b:
        c.fail("context manager", f"__enter__ returned {type(entered).__name__}: must return "
                                  f"the backend")
    ok, _ = c.call("context manager", "__exit__", None, None, None)
    if ok:
        ok, _ = c.call("context manager", "run_trial", c.spec, c.press, seed=seed + 1)
        if ok:
            c.trials += 1
            c.fail("context manager", "the backend ran a trial after its with block: "
                                      "__exit__ must close it")


def _report(c: _Checker, name) -> BackendReport:
    if c.problems:
        raise BackendCheckError(f"backend {name!r} breaks the device contract "
                                f"({len(c.problems)} problem(s)): {'; '.join(c.problems)}",
                                c.problems)
    return BackendReport(name=str(name), reproducible=bool(c.backend.reproducible),
                         checks=tuple(c.checks), trials=c.trials)


def _difference(a: TrialResult, b: TrialResult) -> str:
    for name in ("force_n", "force_true_n", "state", "setpoints_m_s", "u_m_s", "v_v",
                 "friction_coefficient", "lateral_force_n"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return name
    return "events" if a.events != b.events else "features"


# ------------------------------------------------------------------- one result's checks

_MEASURED = ("force_true_n", "force_n", "u_m_s", "v_v", "friction_coefficient",
             "lateral_force_n")


def _trace_problems(r: TrialResult) -> list[str]:
    problems = []
    for name in (*_MEASURED, "setpoints_m_s"):
        a = getattr(r, name)
        if a.dtype.kind != "f" or not np.isfinite(a).all():
            problems.append(f"{name} must be finite floats")
    for name in _MEASURED:
        if getattr(r, name).dtype != np.float32:
            problems.append(f"{name} is {getattr(r, name).dtype}: the measured traces are "
                            f"float32, as the wire and traces.parquet hold them (build the "
                            f"result with psychoclick.device.backend.trial_result)")
    return problems


def _samples(r: TrialResult) -> dict[str, int | None] | str:
    """The events as sample indices of the trace, or what is wrong with their times."""
    out = {}
    for name in ("t_f1_s", "t_f2_s", "t_release_s"):
        t = getattr(r.events, name)
        if t is None:
            out[name] = None
            continue
        k = t / r.sample_period_s
        if not (isinstance(t, float | int) and math.isfinite(t) and abs(k - round(k)) < 1e-6):
            return f"events.{name} = {t!r}: must be a sample's time (a multiple of " \
                   f"sample_period_s = {r.sample_period_s:g} s)"
        out[name] = int(round(k))
    return out


def _event_problems(r: TrialResult, backend) -> list[str]:
    from psychoclick.device.stream_checks import check_events

    ks = _samples(r)
    if isinstance(ks, str):
        return [ks]
    k1, k2, kr = ks["t_f1_s"], ks["t_f2_s"], ks["t_release_s"]
    t = r.force_n.size
    present = [k for k in (k1, k2, kr) if k is not None]
    if any(not 0 <= k < t for k in present):
        return [f"events at samples {present} outside the trace's {t} samples"]
    if (k1 is None and present) or present != sorted(set(present)):
        return [f"events f1 {k1}, f2 {k2}, release {kr}: must come in the order f1, f2, "
                f"release (f2 and the release only after f1)"]
    implied = (("no_f1", "no_f2") if k1 is None else
               (("no_f2",) if k2 is None else ()) + (("no_release",) if kr is None else ()))
    if tuple(r.events.flags) != implied:
        return [f"flags {tuple(r.events.flags)}: the events imply {implied}"]
    if r.sample_period_s != backend.sample_period_s:
        return []  # a decimated trace does not hold every reading the device compared
    try:
        check_events(np.asarray(r.force_n, dtype=np.float64), *(-1 if k is None else k
                                                                 for k in (k1, k2, kr)),
                     f1_n=r.spec.f1_n, f2_n=r.spec.f2_n, release_n=r.spec.release_n,
                     debounce=click.DEBOUNCE_SAMPLES)
    except DeviceError as exc:
        return [f"{exc} (the threshold logic of docs/wire-protocol.md section 4)"]
    return []


def _derived_problems(r: TrialResult, tactile: TactileModel) -> list[str]:
    """The state, friction, tangential force and features are those trial_result derives."""
    ks = _samples(r)
    ev = click.ClickEvents(k_f1=ks["t_f1_s"], k_f2=ks["t_f2_s"], k_release=ks["t_release_s"],
                           flags=tuple(r.events.flags))
    problems = []
    if not np.array_equal(r.state, click.state_trace(ev, r.force_n.size)):
        problems.append("state is not the one the events give (0 idle, 1 after f1, 2 after "
                        "f2, 3 released)")
    mu, stim = recorded_traces(r.u_m_s, r.force_true_n, r.spec.drive_frequency_hz, tactile)
    if not (np.array_equal(mu, r.friction_coefficient) and np.array_equal(stim,
                                                                         r.lateral_force_n)):
        problems.append("friction_coefficient and lateral_force_n are not those of the "
                        "velocities and force (psychoclick.device.tactile.recorded_traces)")
    elif features(mu, stim, ev.k_f1, ev.k_f2, r.sample_period_s, tactile) != r.features:
        problems.append("features are not those of the recorded traces "
                        "(psychoclick.device.tactile.features)")
    return problems
