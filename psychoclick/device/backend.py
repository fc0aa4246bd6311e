"""The device contract: what every backend (simulated, serial, a lab's own) promises.

:class:`DeviceBackend` is a ``typing.Protocol``, like Gymnasium's ``Env``, and it declares
everything a session uses: ``name``; ``reproducible`` (True: the same spec, press and seed
give the same trial, so a missing trace can be recomputed from its seed); the device's
``sample_period_s``; ``max_batch``, the most trials ``run_batch`` is handed at once (1: a
session runs and records one trial at a time, so a failure loses only the trial in
flight); ``reset(*, seed)``; ``run_trial`` and ``run_batch`` from
:class:`~psychoclick.device.trial_spec.TrialSpec` objects; ``close``; the context manager.
Results are frozen :class:`TrialResult` objects. The ``press`` argument is the simulated
finger: a hardware backend measures the real one and ignores it.

:class:`BackendBase` is the base class a lab's backend derives from: it implements
everything but ``run_trial`` (a one-trial-at-a-time ``run_batch``, seeds drawn from the
reset's generator, the closed state, the context manager; not reproducible, ``max_batch``
1). :func:`psychoclick.device.check_backend` is the conformance check a lab runs on its
backend, as Gymnasium's ``check_env``; a session checks every batch a backend returns
(:class:`CheckedBackend`), so a backend that breaks the contract fails in one line.

:func:`trial_result` is the one way a backend turns traces into a :class:`TrialResult`: the
simulated plate hands it the traces it computed, the serial backend the traces the device
streamed, a lab's backend its own; each trace is kept at float32, the precision of the wire
and of traces.parquet, and the friction, tangential force and tactile features come from
those float32 traces through :mod:`psychoclick.device.tactile` in the same way (there is no
second feature path), so a trial's features can be recomputed from its record.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, Self, runtime_checkable

import numpy as np

from psychoclick.components import COMPONENTS
from psychoclick.device import click
from psychoclick.device.press_model import PressProfile
from psychoclick.device.tactile import TactileFeatures, TactileModel, features, recorded_traces
from psychoclick.device.trial_spec import TrialSpec
from psychoclick.errors import DeviceError
from psychoclick.physics.controller import SAMPLE_PERIOD_S


@dataclass(frozen=True, kw_only=True)
class TrialEvents:
    """Event times from the trial start, in s (None when not reached), and flags."""

    t_f1_s: float | None
    t_f2_s: float | None
    t_release_s: float | None
    flags: tuple[str, ...]


@dataclass(frozen=True, kw_only=True, eq=False)
class TrialResult:
    """One press: traces at the force/control rate, events and tactile features.

    The measured traces are float32 (the wire's and traces.parquet's precision): forces,
    velocities, voltages, and what :func:`~psychoclick.device.tactile.recorded_traces`
    derives from them, the friction coefficient and the tangential stimulus force
    ``lateral_force_n`` (the ellipse's push plus the shear the friction drop releases),
    from which the features come. The set-points (float64) are the configured values, the
    state (int8) follows from the events."""

    spec: TrialSpec
    press: PressProfile
    seed: int
    sample_period_s: float
    force_true_n: np.ndarray  # (T,) the true normal force (the measured one on hardware)
    force_n: np.ndarray  # (T,) as the sensor measured it
    state: np.ndarray
    setpoints_m_s: np.ndarray  # (T, 4)
    u_m_s: np.ndarray  # (T, 4) measured (d,q) velocities
    v_v: np.ndarray  # (T, 4) applied voltages
    friction_coefficient: np.ndarray
    lateral_force_n: np.ndarray  # the tangential stimulus F_t (device.tactile)
    events: TrialEvents
    features: TactileFeatures

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.force_n.size) * self.sample_period_s

    @property
    def peak_force_n(self) -> float:
        return float(self.force_true_n.max())

    def to_pandas(self):
        """The traces with the columns of docs/data-format.md (a ``pandas.DataFrame``)."""
        import pandas as pd

        data = {"t_s": self.t_s, "force_n": self.force_n, "state": self.state}
        for j, c in enumerate(COMPONENTS):
            data[f"ref_{c}_m_s"] = self.setpoints_m_s[:, j]
        for j, c in enumerate(COMPONENTS):
            data[f"u_{c}_m_s"] = self.u_m_s[:, j]
        for j, c in enumerate(COMPONENTS):
            data[f"v_{c}_v"] = self.v_v[:, j]
        data["friction_coefficient"] = self.friction_coefficient
        data["lateral_force_n"] = self.lateral_force_n
        return pd.DataFrame(data)

    def equals(self, other: TrialResult) -> bool:
        """Bitwise equality of every trace, event and feature."""
        arrays = ("force_true_n", "force_n", "state", "setpoints_m_s", "u_m_s", "v_v",
                  "friction_coefficient", "lateral_force_n")
        return (self.spec == other.spec and self.events == other.events
                and self.features == other.features and self.seed == other.seed
                and all(np.array_equal(getattr(self, a), getattr(other, a)) for a in arrays))


@dataclass(frozen=True, kw_only=True)
class FeatureResult:
    """What a participant model needs from a press, without the traces."""

    spec: TrialSpec
    seed: int
    events: TrialEvents
    features: TactileFeatures
    peak_force_n: float


@runtime_checkable
class DeviceBackend(Protocol):
    """The contract of a device (simulated or hardware): everything a session uses of it
    (module docstring). ``psychoclick.device.check_backend`` checks a backend against it."""

    #: a short name for messages (``simulated``, ``serial``, the entry point's)
    name: str
    #: the same spec, press and seed give the same trial (an emulator given the host's
    #: press); a real finger cannot be repeated: False
    reproducible: bool
    #: the device's sample period (s): the force sampling and control rate
    sample_period_s: float
    #: the most trials :meth:`run_batch` is handed at once (>= 1)
    max_batch: int

    def reset(self, *, seed: int | None = None) -> None:
        """Ready to run trials (reopened if closed); ``seed`` seeds the trials run without
        one."""

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult:
        """One trial; :class:`~psychoclick.errors.DeviceError` (one line) if it fails."""

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None]) -> list[TrialResult]:
        """``len(specs)`` trials, in order, each what :meth:`run_trial` gives for it; a
        DeviceError if the three sequences differ in length."""

    def close(self) -> None:
        """Release the device: a closed device refuses trials until :meth:`reset`."""

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc) -> None: ...


#: what a DeviceBackend has (the Protocol's members), for the messages that name the missing
CONTRACT: tuple[str, ...] = ("name", "reproducible", "sample_period_s", "max_batch", "reset",
                             "run_trial", "run_batch", "close", "__enter__", "__exit__")


def missing_members(backend) -> list[str]:
    """The members of :class:`DeviceBackend` that ``backend`` lacks (callable ones must be
    callable)."""
    methods = {"reset", "run_trial", "run_batch", "close", "__enter__", "__exit__"}
    return [m for m in CONTRACT if not hasattr(backend, m)
            or (m in methods and not callable(getattr(backend, m)))]


def require_backend(backend, what: str) -> None:
    """A DeviceError line unless ``backend`` has every member of :class:`DeviceBackend`
    (``what`` names where it came from)."""
    missing = missing_members(backend)
    if missing:
        raise DeviceError(f"{what} gives a {type(backend).__name__}, which is not a "
                          f"DeviceBackend: it lacks {', '.join(missing)} (derive it from "
                          f"psychoclick.device.backend.BackendBase; "
                          f"psychoclick.device.check_backend checks a backend)")


class BackendBase:
    """What a backend needs but ``run_trial``: derive a lab's backend from it and write
    ``run_trial`` (and ``name``; ``sample_period_s`` if the device does not sample at 10
    kHz; ``reproducible`` True only if a trial repeats from its spec, press and seed).

    ``run_batch`` runs the trials one at a time through ``run_trial``; ``reset`` seeds the
    generator that draws a seed for a trial run without one (:meth:`trial_seed`) and
    reopens; ``close`` makes ``run_trial``'s :meth:`check_open` refuse work; the context
    manager closes. A subclass may keep its own state in ``__init__`` or as a dataclass.
    """

    name: str = "device"
    reproducible: bool = False
    sample_period_s: float = SAMPLE_PERIOD_S
    max_batch: int = 1
    _rng: np.random.Generator | None = None
    _closed: bool = False

    def reset(self, *, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        self._closed = False

    def close(self) -> None:
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def check_open(self) -> None:
        """A DeviceError if the device is closed."""
        if self._closed:
            raise DeviceError("the device is closed: call reset() before running trials")

    def trial_seed(self, seed: int | None) -> int:
        """``seed``, or one drawn from the reset's generator when it is None."""
        if seed is not None:
            return int(seed)
        if self._rng is None:
            self._rng = np.random.default_rng()
        return int(self._rng.integers(2**63))

    def batch_seeds(self, specs: Sequence, presses: Sequence, seeds: Sequence) -> list[int]:
        """The seeds of a batch (each drawn if None, in order), after checking that the
        device is open and the three sequences have one entry per trial."""
        self.check_open()
        if not (len(specs) == len(presses) == len(seeds)):
            raise DeviceError(f"run_batch needs as many presses and seeds as specs (got "
                              f"{len(specs)}, {len(presses)}, {len(seeds)})")
        return [self.trial_seed(s) for s in seeds]

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult:
        raise NotImplementedError(f"{type(self).__name__} must implement run_trial")

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None]) -> list[TrialResult]:
        """The trials one after the other, through :meth:`run_trial`."""
        drawn = self.batch_seeds(specs, presses, seeds)
        return [self.run_trial(spec, press, seed=seed)
                for spec, press, seed in zip(specs, presses, drawn, strict=True)]


def trial_events(ev: click.ClickEvents, sample_period_s: float) -> TrialEvents:
    """Event sample indices as times from the trial start."""

    def t(k):
        return None if k is None else k * sample_period_s

    return TrialEvents(t_f1_s=t(ev.k_f1), t_f2_s=t(ev.k_f2), t_release_s=t(ev.k_release),
                       flags=ev.flags)


def trial_result(*, spec: TrialSpec, press: PressProfile, seed: int, sample_period_s: float,
                 events: click.ClickEvents, force_true_n: np.ndarray, force_n: np.ndarray,
                 setpoints_m_s: np.ndarray, u_m_s: np.ndarray, v_v: np.ndarray,
                 tactile: TactileModel) -> TrialResult:
    """A :class:`TrialResult` from a press's traces (all at ``sample_period_s``) and its
    events (sample indices at that period): the force, velocity and voltage traces kept at
    float32 (as a device's wire delivers them: float64 ones are rounded), the state from
    the events, and the friction, tangential force and tactile features from the float32
    velocities and normal force (:func:`~psychoclick.device.tactile.recorded_traces`, then
    :func:`~psychoclick.device.tactile.features` on those float32 traces)."""
    def f32(a):
        return np.ascontiguousarray(a, dtype=np.float32)

    force_true_n, force_n, u_m_s, v_v = (f32(a) for a in (force_true_n, force_n, u_m_s, v_v))
    mu, stim = recorded_traces(u_m_s, force_true_n, spec.drive_frequency_hz, tactile)
    feats = features(mu, stim, events.k_f1, events.k_f2, sample_period_s, tactile)
    return TrialResult(
        spec=spec, press=press, seed=int(seed), sample_period_s=sample_period_s,
        force_true_n=force_true_n, force_n=force_n,
        state=click.state_trace(events, force_n.size),
        setpoints_m_s=np.asarray(setpoints_m_s, dtype=np.float64), u_m_s=u_m_s, v_v=v_v,
        friction_coefficient=mu, lateral_force_n=stim,
        events=trial_events(events, sample_period_s), features=feats,
    )


def result_problems(result, spec: TrialSpec, seed: int | None) -> list[str]:
    """What is wrong with ``result`` as the answer to a trial of ``spec`` with ``seed``
    (None: any seed): its type, spec and seed, and traces of one length with the shapes
    of :class:`TrialResult`. Cheap: a session checks every result with it."""
    if not isinstance(result, TrialResult):
        return [f"a {type(result).__name__}, not a TrialResult (build one with "
                f"psychoclick.device.backend.trial_result)"]
    problems = []
    if result.spec != spec:
        problems.append("a result for another spec than the one asked for")
    if seed is not None and result.seed != int(seed):
        problems.append(f"a result of seed {result.seed}, not of the seed asked for ({seed})")
    period = result.sample_period_s
    if not (isinstance(period, float | int) and np.isfinite(period) and period > 0):
        problems.append(f"sample_period_s {period!r}: must be a number > 0")
    force = result.force_n
    if not (isinstance(force, np.ndarray) and force.ndim == 1 and force.size >= 1):
        return [*problems, f"force_n of shape {np.shape(force)}: must be (T,) with T >= 1"]
    t = force.size
    shapes = {"force_true_n": (t,), "state": (t,), "friction_coefficient": (t,),
              "lateral_force_n": (t,), "setpoints_m_s": (t, 4), "u_m_s": (t, 4), "v_v": (t, 4)}
    for name, shape in shapes.items():
        a = getattr(result, name)
        if not isinstance(a, np.ndarray) or a.shape != shape:
            problems.append(f"{name} of shape {np.shape(a)}: must be {shape} (as force_n)")
    if not isinstance(result.events, TrialEvents):
        problems.append(f"events a {type(result.events).__name__}, not TrialEvents")
    if not isinstance(result.features, TactileFeatures):
        problems.append(f"features a {type(result.features).__name__}, not TactileFeatures")
    return problems


class CheckedBackend:
    """A backend as a session uses it: a call that fails with anything but a DeviceError,
    or a result that breaks the contract (:func:`result_problems`), is one DeviceError
    line naming the backend, before anything of the trial is recorded; the session then
    aborts, resumable. A DeviceError passes unchanged (it keeps its class)."""

    def __init__(self, backend):
        require_backend(backend, f"the device backend {type(backend).__name__}")
        self.backend = backend
        self.name = str(backend.name)

    def _broken(self, what: str) -> DeviceError:
        return DeviceError(f"device backend {self.name!r} broke its contract: {what} "
                           f"(psychoclick.device.check_backend checks a backend)")

    def _call(self, method: str, *args, **kwargs):
        try:
            return getattr(self.backend, method)(*args, **kwargs)
        except DeviceError:
            raise
        except Exception as exc:  # a backend reports its failures as DeviceError
            text = " ".join(str(exc).split())[:300]
            raise self._broken(f"{method} raised {type(exc).__name__}"
                               + (f": {text}" if text else "")) from exc

    @property
    def reproducible(self) -> bool:
        value = self.backend.reproducible
        if not isinstance(value, bool | np.bool_):
            raise self._broken(f"reproducible is {value!r}, not True or False")
        return bool(value)

    @property
    def sample_period_s(self) -> float:
        value = self.backend.sample_period_s
        if isinstance(value, bool) or not isinstance(value, float | int) or not (
                np.isfinite(value) and value > 0):
            raise self._broken(f"sample_period_s is {value!r}, not a number > 0")
        return float(value)

    @property
    def max_batch(self) -> int:
        value = self.backend.max_batch
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise self._broken(f"max_batch is {value!r}, not an integer >= 1")
        return int(value)

    def reset(self, *, seed: int | None = None) -> None:
        self._call("reset", seed=seed)

    def close(self) -> None:
        self._call("close")

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult:
        result = self._call("run_trial", spec, press, seed=seed)
        problems = result_problems(result, spec, seed)
        if problems:
            raise self._broken(f"run_trial returned {'; '.join(problems)}")
        return result

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None]) -> list[TrialResult]:
        results = self._call("run_batch", specs, presses, seeds)
        if not isinstance(results, list | tuple) or len(results) != len(specs):
            size = len(results) if isinstance(results, list | tuple) else type(results).__name__
            raise self._broken(f"run_batch returned {size} for {len(specs)} trial(s): must be "
                               f"a list of one TrialResult per trial")
        for i, (result, spec, seed) in enumerate(zip(results, specs, seeds, strict=True)):
            problems = result_problems(result, spec, seed)
            if problems:
                raise self._broken(f"run_batch returned, for trial {i + 1} of {len(specs)}, "
                                   f"{'; '.join(problems)}")
        return list(results)
