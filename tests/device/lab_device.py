"""A lab's own device backend, written as a third party writes one: a class derived from
``psychoclick.device.backend.BackendBase`` that implements ``run_trial``, and a factory the
lab's package declares in the ``psychoclick.backends`` entry-point group
(tests/device/test_lab_backend.py registers this module that way).

The "bench rig" reads its traces from an instrument; here the instrument is the simulated
plate (``SimulatedDevice``), so the rig's trials are reproducible and equal the in-process
ones. What a real rig would do is the same: hand the traces it measured and the events its
DSP found to ``trial_result``, which computes the rest as psychoclick does.

URL query ``fault``: ``raise-after-N`` (a ValueError from trial N + 1 on), ``wrong-seed``
(each result names another seed), ``wrong-features`` (features not those of its traces),
``noisy`` (claims reproducible, adds unseeded noise), ``no-close`` (close does nothing).
"""

from __future__ import annotations

from dataclasses import replace
from urllib.parse import parse_qs, urlsplit

import numpy as np

from psychoclick.device import click
from psychoclick.device.backend import BackendBase, trial_result
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.plate import PlateParameters


class BenchRig(BackendBase):
    """A lab's device: ``run_trial`` is all it writes."""

    name = "bench"
    reproducible = True

    def __init__(self, url: str, *, plate=None, finger=None, fault: str = ""):
        self.url = url
        self.fault = fault
        self.trials = 0
        self._instrument = SimulatedDevice(plate=plate or PlateParameters(),
                                           finger=finger or FingerLoad())
        self._noise = np.random.default_rng()

    def close(self) -> None:
        if self.fault != "no-close":
            super().close()

    def run_trial(self, spec, press, *, seed=None):
        self.check_open()
        seed = self.trial_seed(seed)
        self.trials += 1
        if self.fault.startswith("raise-after-") and self.trials > int(self.fault[12:]):
            raise ValueError(f"the rig's ADC overflowed on trial {self.trials}")
        raw = self._instrument.run_trial(spec, press, seed=seed)  # what the rig measured
        period = raw.sample_period_s
        events = click.ClickEvents(
            **{k: None if t is None else int(round(t / period))
               for k, t in (("k_f1", raw.events.t_f1_s), ("k_f2", raw.events.t_f2_s),
                            ("k_release", raw.events.t_release_s))}, flags=raw.events.flags)
        u = raw.u_m_s
        if self.fault == "noisy":
            u = u + self._noise.normal(0.0, 1e-4, u.shape)
        result = trial_result(spec=spec, press=press, seed=seed, sample_period_s=period,
                              events=events, force_true_n=raw.force_true_n,
                              force_n=raw.force_n, setpoints_m_s=raw.setpoints_m_s, u_m_s=u,
                              v_v=raw.v_v, tactile=self._instrument.tactile)
        if self.fault == "wrong-seed":
            result = replace(result, seed=seed + 1)
        if self.fault == "wrong-features":
            result = replace(result, features=replace(result.features, lateral_step_n=1.0))
        return result


def open_rig(url: str, *, plate=None, finger=None, **options) -> BenchRig:
    """The entry point: ``bench://NAME[?fault=...]``."""
    fault = parse_qs(urlsplit(url).query).get("fault", [""])[0]
    return BenchRig(url, plate=plate, finger=finger, fault=fault)


class OldRig:
    """A backend written to the Protocol as it was (name, reset, run_trial, close, the
    context manager): no run_batch, reproducible, sample_period_s, max_batch."""

    name = "old"

    def __init__(self, url: str):
        self.rig = BenchRig(url)

    def reset(self, *, seed=None) -> None:
        self.rig.reset(seed=seed)

    def run_trial(self, spec, press, *, seed=None):
        return self.rig.run_trial(spec, press, seed=seed)

    def close(self) -> None:
        self.rig.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_old_rig(url: str, *, plate=None, finger=None, **options) -> OldRig:
    return OldRig(url)
