"""Device backends: what runs a press and reports what happened.

:class:`DeviceBackend` is the contract (a ``typing.Protocol``, like Gymnasium's ``Env``): reset
with a seed, run one trial from a :class:`~psychoclick.conditions.TrialSpec`, close; usable
as a context manager; it returns frozen :class:`TrialResult` objects. The simulated plate
(:class:`SimulatedDevice`) implements it; a hardware backend would talk to the DSP over USB
(the paper's laptop sends f1 and the set-points) and report the measured traces. The
``press`` argument is the simulated finger: a hardware backend measures the real one and
ignores it. ``tests/test_device.py`` holds the conformance check every backend must pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, Self, runtime_checkable

import numpy as np
import pandas as pd

from . import click
from .closed_loop import COMPONENTS, simulate
from .conditions import TrialSpec
from .controller import SAMPLE_PERIOD_S
from .errors import DeviceError
from .finger import FingerLoad
from .plate import PlateParameters
from .press import (
    MARGIN_SD,
    PressModel,
    PressProfile,
    SensorNoise,
    force_samples,
    force_trace,
    segment_bounds,
    sensor_reading,
)
from .tactile import TactileFeatures, TactileModel, feature_end, features, tactile_traces


@dataclass(frozen=True, kw_only=True)
class TrialEvents:
    """Event times from the trial start, in s (None when not reached), and flags."""

    t_f1_s: float | None
    t_f2_s: float | None
    t_release_s: float | None
    flags: tuple[str, ...]


@dataclass(frozen=True, kw_only=True, eq=False)
class TrialResult:
    """One press: traces at the force/control rate, events and tactile features."""

    spec: TrialSpec
    press: PressProfile
    seed: int
    sample_period_s: float
    force_true_n: np.ndarray
    force_n: np.ndarray  # as the sensor measured it
    state: np.ndarray
    setpoints_m_s: np.ndarray  # (T, 4)
    u_m_s: np.ndarray  # (T, 4) measured (d,q) velocities
    v_v: np.ndarray  # (T, 4) applied voltages
    friction_coefficient: np.ndarray
    lateral_force_n: np.ndarray
    events: TrialEvents
    features: TactileFeatures

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.force_n.size) * self.sample_period_s

    @property
    def peak_force_n(self) -> float:
        return float(self.force_true_n.max())

    def to_pandas(self) -> pd.DataFrame:
        """The traces with the columns of docs/data-format.md."""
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
    """The contract of a device (simulated or hardware)."""

    name: str

    def reset(self, *, seed: int | None = None) -> None: ...

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult: ...

    def close(self) -> None: ...

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc) -> None: ...


@dataclass(kw_only=True)
class SimulatedDevice:
    """The paper's plate, controller, force sensor and DSP logic, simulated.

    plate: the true plate; controller_plate: what the controller was tuned on (default the
    same); finger: the finger's load on the plate; press_model: its sensor_noise_n is the
    force sensor's noise.
    """

    plate: PlateParameters = field(default_factory=PlateParameters)
    controller_plate: PlateParameters | None = None
    finger: FingerLoad = field(default_factory=FingerLoad)
    tactile: TactileModel = field(default_factory=TactileModel)
    press_model: PressModel = field(default_factory=PressModel)
    sample_period_s: float = SAMPLE_PERIOD_S
    name: str = "simulated"
    _rng: np.random.Generator = field(default_factory=np.random.default_rng, repr=False)
    _closed: bool = field(default=False, repr=False)

    def reset(self, *, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        self._closed = False

    def close(self) -> None:
        self._closed = True

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult:
        return self.run_batch([spec], [press], [seed])[0]

    def run_batch(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                  seeds: Sequence[int | None]) -> list[TrialResult]:
        """Many trials in one kernel call per controller setting; identical to one at a time
        (the kernel is causal and per-trial, so padding the shorter trials changes nothing)."""
        if self._closed:
            raise DeviceError("the device is closed: call reset() before running trials")
        if not (len(specs) == len(presses) == len(seeds)):
            raise DeviceError(f"run_batch needs as many presses and seeds as specs (got "
                              f"{len(specs)}, {len(presses)}, {len(seeds)})")
        seeds = [int(self._rng.integers(2**63)) if s is None else int(s) for s in seeds]
        prepared = [self._prepare(s, p, sd) for s, p, sd in zip(specs, presses, seeds, strict=True)]
        out: list[TrialResult | None] = [None] * len(specs)
        groups: dict[tuple, list[int]] = {}
        for i, s in enumerate(specs):
            groups.setdefault((s.controller, s.fidelity, s.open_loop), []).append(i)
        for (settings, fidelity, open_loop), idx in groups.items():
            n_max = max(prepared[i]["n"] for i in idx)
            cmd = np.zeros((len(idx), n_max, 4))
            en = np.zeros((len(idx), n_max, 2), dtype=bool)
            force = np.zeros((len(idx), n_max))
            for j, i in enumerate(idx):
                p = prepared[i]
                cmd[j, : p["n"]] = p["drive"]
                en[j, : p["n"]] = p["enable"]
                force[j, : p["n"]] = p["force_true"]
            res = simulate(self.plate, cmd, enable=en, force_n=force,
                           drive_frequency_hz=np.array([specs[i].drive_frequency_hz for i in idx]),
                           settings=settings, controller_plate=self.controller_plate,
                           finger=self.finger, fidelity=fidelity, closed_loop=not open_loop)
            drive_hz = np.array([specs[i].drive_frequency_hz for i in idx])
            mu, lateral, stim = tactile_traces(res.u_m_s, force, drive_hz, self.tactile)
            for j, i in enumerate(idx):
                n = prepared[i]["n"]
                # views into the batch arrays: no copy on the hot path
                out[i] = self._finish(specs[i], presses[i], seeds[i], prepared[i],
                                      res.u_m_s[j, :n], res.v_v[j, :n], mu[j, :n],
                                      lateral[j, :n], stim[j, :n])
        return out  # type: ignore[return-value]

    def run_features(self, specs: Sequence[TrialSpec], presses: Sequence[PressProfile],
                     seeds: Sequence[int]) -> list[FeatureResult]:
        """Events and features of many presses, simulating only what the features need.

        Identical to ``run_batch`` (tested) but much cheaper: the sensor is read until just
        past f2 and around the release only (:class:`~psychoclick.press.SensorNoise`; exact
        but for events that need an 8-sd noise excursion, probability < 1e-15 a trial), and
        the plate is simulated from the first drive sample, before which it is exactly at
        rest, to 10 ms after f2 (:func:`~psychoclick.tactile.feature_end`). The carrier
        fidelity's absolute carrier phase then differs, which changes its lock-in output by
        ~1e-4 relative; the averaged fidelity is exactly time-invariant.
        """
        if self._closed:
            raise DeviceError("the device is closed: call reset() before running trials")
        period = self.sample_period_s
        out: list[FeatureResult | None] = [None] * len(specs)
        groups: dict[tuple, list[tuple[int, int, int, dict]]] = {}
        for i, (spec, press, seed) in enumerate(zip(specs, presses, seeds, strict=True)):
            noise = self.press_model.sensor_noise_n
            k_rise, k_low, n_all = segment_bounds(press, spec.release_n, noise, period)
            sensor = SensorNoise(seed=seed, noise_n=noise, bounds=(k_rise, k_low, n_all))
            # read the rise until the true force is 8 sd past f2 (plus the debounce): if f2
            # fires, it fires there, exactly as in the full trace
            f_rise = force_samples(press, 0, k_rise, period)
            past = np.flatnonzero(f_rise > spec.f2_n + MARGIN_SD * noise)
            k_need = k_rise if past.size == 0 else min(int(past[0]) + click.DEBOUNCE_SAMPLES + 1, k_rise)
            f_meas = f_rise[:k_need] + sensor.segment(0, k_need)
            ev = click.detect_events(f_meas, f1_n=spec.f1_n, f2_n=spec.f2_n,
                                     release_n=spec.release_n)
            k_rel = None
            if ev.k_f2 is not None:
                # after f2 the true force stays >= release_n + 8 sd until the low fall
                # (segment_bounds): the release is found there alone, as the full path finds it
                f_low = force_samples(press, k_low, n_all, period)
                below = np.flatnonzero(f_low < spec.release_n - MARGIN_SD * noise)
                k_stop = f_low.size if below.size == 0 else min(int(below[0]) + click.DEBOUNCE_SAMPLES + 1, f_low.size)
                k_rel = click.find_release(f_low[:k_stop] + sensor.segment(2, k_stop), 0,
                                           spec.release_n, offset=k_low)
            if ev.k_f2 is not None and k_rel is not None:
                ev = click.ClickEvents(k_f1=ev.k_f1, k_f2=ev.k_f2, k_release=k_rel, flags=())
            else:
                # f2 not reached in the rise (or no release found): the whole press, as in run_batch
                f_true = force_trace(press, sample_period_s=period)
                f_meas = sensor_reading(f_true, press, noise, seed, spec.release_n, period)
                ev = click.detect_events(f_meas, f1_n=spec.f1_n, f2_n=spec.f2_n,
                                         release_n=spec.release_n)
            f_true = f_rise if ev.k_f2 is not None and ev.k_release is not None else force_trace(
                press, sample_period_s=period)
            n = min(feature_end(ev.k_f1, ev.k_f2, period) + 1, n_all)
            if f_true.size < n:
                f_true = force_samples(press, 0, n, period)
            cmd, enable = click.drive_commands(spec, ev, n, period)
            on = np.flatnonzero(enable.any(axis=1))
            start = max(int(on[0]) - 1, 0) if on.size else n
            p = {"ev": ev, "cmd": cmd, "enable": enable, "force": f_true[:n], "n": n}
            if start >= n:  # nothing driven: the plate stays at rest, no stimulus
                out[i] = self._feature_result(spec, seed, p, np.full(n, self.tactile.mu0),
                                              np.zeros(n), press)
                continue
            groups.setdefault((spec.controller, spec.fidelity, spec.open_loop), []).append(
                (i, start, n, p))
        for (settings, fidelity, open_loop), items in groups.items():
            width = max(n - start for _, start, n, _ in items)
            cmd = np.zeros((len(items), width, 4))
            en = np.zeros((len(items), width, 2), dtype=bool)
            force = np.zeros((len(items), width))
            for j, (i, start, n, p) in enumerate(items):
                drive = self._open_loop_voltages(specs[i], p["cmd"]) if open_loop else p["cmd"]
                cmd[j, : n - start] = drive[start:]
                en[j, : n - start] = p["enable"][start:]
                force[j, : n - start] = p["force"][start:]
            hz = np.array([specs[i].drive_frequency_hz for i, *_ in items])
            res = simulate(self.plate, cmd, enable=en, force_n=force, drive_frequency_hz=hz,
                           settings=settings, controller_plate=self.controller_plate,
                           finger=self.finger, fidelity=fidelity, closed_loop=not open_loop)
            mu_w, _, stim_w = tactile_traces(res.u_m_s, force, hz, self.tactile)
            for j, (i, start, n, p) in enumerate(items):
                # before the first drive sample the plate is at rest: mu = mu0, no stimulus
                mu = np.full(n, self.tactile.mu0)
                stim = np.zeros(n)
                mu[start:] = mu_w[j, : n - start]
                stim[start:] = stim_w[j, : n - start]
                out[i] = self._feature_result(specs[i], seeds[i], p, mu, stim, presses[i])
        return out  # type: ignore[return-value]

    def _feature_result(self, spec, seed, p, mu, stim, press) -> FeatureResult:
        ev = p["ev"]
        feats = features(mu, stim, ev.k_f1, ev.k_f2, self.sample_period_s, self.tactile)
        return FeatureResult(spec=spec, seed=int(seed), events=self._events(ev), features=feats,
                             peak_force_n=float(press.peak_force_n))

    def _events(self, ev: click.ClickEvents) -> TrialEvents:
        def t(k):
            return None if k is None else k * self.sample_period_s

        return TrialEvents(t_f1_s=t(ev.k_f1), t_f2_s=t(ev.k_f2), t_release_s=t(ev.k_release),
                           flags=ev.flags)

    def _prepare(self, spec: TrialSpec, press: PressProfile, seed: int) -> dict:
        f_true = force_trace(press, sample_period_s=self.sample_period_s)
        f_meas = sensor_reading(f_true, press, self.press_model.sensor_noise_n, seed,
                                spec.release_n, self.sample_period_s)
        ev = click.detect_events(f_meas, f1_n=spec.f1_n, f2_n=spec.f2_n, release_n=spec.release_n)
        cmd, enable = click.drive_commands(spec, ev, f_true.size, self.sample_period_s)
        drive = cmd
        if spec.open_loop:
            drive = self._open_loop_voltages(spec, cmd)
        return {"n": f_true.size, "force_true": f_true, "force_meas": f_meas, "events": ev,
                "setpoints": cmd, "drive": drive, "enable": enable}

    def _open_loop_voltages(self, spec: TrialSpec, cmd: np.ndarray) -> np.ndarray:
        """The voltages the (nominal, unloaded) plate needs for the set-points: V = U/steady."""
        nominal = self.controller_plate or self.plate
        v = np.zeros_like(cmd)
        for m, mode in enumerate(nominal.modes):
            per_volt = mode.steady_velocity(1.0, spec.drive_frequency_hz)
            vv = (cmd[:, 2 * m] + 1j * cmd[:, 2 * m + 1]) / per_volt
            v[:, 2 * m], v[:, 2 * m + 1] = vv.real, vv.imag
        return v

    def _finish(self, spec, press, seed, p, u, v, mu, lateral, stim) -> TrialResult:
        ev: click.ClickEvents = p["events"]
        feats = features(mu, stim, ev.k_f1, ev.k_f2, self.sample_period_s, self.tactile)
        return TrialResult(
            spec=spec, press=press, seed=seed, sample_period_s=self.sample_period_s,
            force_true_n=p["force_true"], force_n=p["force_meas"],
            state=click.state_trace(ev, p["n"]), setpoints_m_s=p["setpoints"], u_m_s=u, v_v=v,
            friction_coefficient=mu, lateral_force_n=lateral,
            events=self._events(ev),
            features=feats,
        )
