"""The device contract: what every backend (simulated, serial, a lab's own) promises.

:class:`DeviceBackend` is a ``typing.Protocol``, like Gymnasium's ``Env``: reset with a seed,
run one trial from a :class:`~psychoclick.device.trial_spec.TrialSpec`, close; usable as a
context manager; it returns frozen :class:`TrialResult` objects. The ``press`` argument is the
simulated finger: a hardware backend measures the real one and ignores it. A backend may
say ``reproducible`` (True: the same spec, press and seed give the same trial, so a missing
trace can be recomputed; absent means False).

:func:`trial_result` is the one way a backend turns traces into a :class:`TrialResult`: the
simulated plate hands it the traces it computed, the serial backend the traces the device
streamed, and both get the friction, lateral force and tactile features from
:mod:`psychoclick.device.tactile` in the same way (there is no second feature path).
``tests/device/test_backend_conformance.py`` is the check every backend passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Self, runtime_checkable

import numpy as np

from psychoclick.components import COMPONENTS
from psychoclick.device import click
from psychoclick.device.press_model import PressProfile
from psychoclick.device.tactile import TactileFeatures, TactileModel, features, tactile_traces
from psychoclick.device.trial_spec import TrialSpec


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
    """The contract of a device (simulated or hardware)."""

    name: str

    def reset(self, *, seed: int | None = None) -> None: ...

    def run_trial(self, spec: TrialSpec, press: PressProfile, *, seed: int | None = None
                  ) -> TrialResult: ...

    def close(self) -> None: ...

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc) -> None: ...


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
    events (sample indices at that period): the state from the events, and the friction,
    lateral force and tactile features from the measured velocities and the normal force
    (:func:`~psychoclick.device.tactile.tactile_traces`, then
    :func:`~psychoclick.device.tactile.features`)."""
    mu, lateral, stim = tactile_traces(u_m_s, force_true_n, spec.drive_frequency_hz, tactile,
                                       parallel=False)
    feats = features(mu, stim, events.k_f1, events.k_f2, sample_period_s, tactile)
    return TrialResult(
        spec=spec, press=press, seed=seed, sample_period_s=sample_period_s,
        force_true_n=force_true_n, force_n=force_n,
        state=click.state_trace(events, force_n.size), setpoints_m_s=setpoints_m_s,
        u_m_s=u_m_s, v_v=v_v, friction_coefficient=mu, lateral_force_n=lateral,
        events=trial_events(events, sample_period_s), features=feats,
    )
