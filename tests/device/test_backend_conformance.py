"""Every DeviceBackend passes the same checks (issue 14, item 4): the in-process simulation
and the serial backend talking to ``psychoclick emulate --speed max`` on 127.0.0.1; and the
paper's trials through the wire equal the in-process ones (traces to float32 rounding)."""

from __future__ import annotations

import numpy as np
import pytest
from support import HANG_S

from psychoclick.device.backend import DeviceBackend, TrialResult
from psychoclick.device.backends import open_backend
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C0, C1, C2, TrialSpec
from psychoclick.errors import DeviceError

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
FLOAT32_STREAMED = ("force_n", "force_true_n", "u_m_s", "v_v")
EXACT = ("state", "setpoints_m_s")


@pytest.fixture(params=["simulated", "serial"])
def make_backend(request):
    """A factory of fresh backends of one kind."""
    if request.param == "simulated":
        return SimulatedDevice
    url = request.getfixturevalue("max_emulator").url
    return lambda: SerialDevice(url=url)


def test_backend_conformance(make_backend):
    """Protocol, context manager, seeded reset, frozen results, same seed same result,
    batch equals one at a time, a closed device refuses work and reset reopens it."""
    with make_backend() as dev:
        assert isinstance(dev, DeviceBackend) and isinstance(dev.name, str)
        assert dev.reproducible  # both: the same spec, press and seed, the same trial
        dev.reset(seed=5)
        r1 = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
        r2 = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
        assert isinstance(r1, TrialResult) and r1.equals(r2)
        with pytest.raises(AttributeError):
            r1.seed = 4  # frozen
        df = r1.to_pandas()
        assert {"t_s", "force_n", "state", "u_bq_m_s", "v_bq_v", "ref_bq_m_s",
                "friction_coefficient", "lateral_force_n"} <= set(df.columns)
        assert len(df) == r1.force_n.size and r1.sample_period_s == 1e-4
        assert r1.events.t_f1_s is not None and r1.events.t_f2_s is not None
        dev.reset(seed=5)
        a = dev.run_trial(TrialSpec(condition=C0), PRESS)
        dev.reset(seed=5)
        b = dev.run_trial(TrialSpec(condition=C0), PRESS)
        assert a.equals(b)
        specs = [TrialSpec(condition=c) for c in (C0, C1, C2)]
        batch = dev.run_batch(specs, [PRESS] * 3, [7, 8, 9])
        for spec, seed, r in zip(specs, (7, 8, 9), batch, strict=True):
            assert r.equals(dev.run_trial(spec, PRESS, seed=seed))
        with pytest.raises(DeviceError, match="as many presses and seeds"):
            dev.run_batch(specs, [PRESS], [1])
    with pytest.raises(DeviceError, match="closed"):
        dev.run_trial(TrialSpec(condition=C1), PRESS, seed=1)
    dev.reset(seed=0)
    assert dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3).equals(r1)
    dev.close()


def _paper_trials(n: int):
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants, trial_draws

    study = load_protocol("protocols/paper.yaml").study()
    draws = [d for p in participants(study)[:2] for d in trial_draws(study, p)][:n]
    return [d.spec for d in draws], [d.press for d in draws], [d.device_seed for d in draws]


def _f32(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float32).astype(np.float64)


def test_paper_trials_through_the_emulator_equal_the_simulation(max_emulator):
    specs, presses, seeds = _paper_trials(20)
    assert {s.condition.name for s in specs} == {"C0", "C1", "C2"}
    expected = SimulatedDevice().run_batch(specs, presses, seeds)
    with open_backend(max_emulator.url) as dev:
        got = dev.run_batch(specs, presses, seeds)
    for e, g in zip(expected, got, strict=True):
        assert g.spec == e.spec and g.seed == e.seed and g.press == e.press
        assert g.events == e.events
        for name in FLOAT32_STREAMED:
            assert np.array_equal(getattr(g, name), _f32(getattr(e, name))), name
        for name in EXACT:
            assert np.array_equal(getattr(g, name), getattr(e, name)), name
        # computed by the host from the float32 traces, with tactile.py
        np.testing.assert_allclose(g.friction_coefficient, e.friction_coefficient, atol=1e-6)
        np.testing.assert_allclose(g.lateral_force_n, e.lateral_force_n, atol=1e-6)
        fe, fg = e.features.to_dict(), g.features.to_dict()
        assert fg["t_stimulus_s"] == fe["t_stimulus_s"]
        assert fg["lateral_step_duration_s"] == fe["lateral_step_duration_s"]
        for name, value in fe.items():
            if value is not None:
                assert fg[name] == pytest.approx(value, rel=1e-5, abs=1e-7), name


def test_open_backend_by_url(max_emulator):
    from psychoclick.physics.finger import FingerLoad
    from psychoclick.physics.plate import PlateParameters

    finger = FingerLoad(bending_damping_n_s_m_at_1n=4.0)
    for url in (None, "simulated", "simulated://"):
        dev = open_backend(url, plate=PlateParameters(), finger=finger)
        assert isinstance(dev, SimulatedDevice) and dev.finger == finger
    with open_backend(max_emulator.url, plate=PlateParameters(), finger=finger,
                      timeout_s=HANG_S) as dev:
        assert isinstance(dev, SerialDevice) and dev.finger == finger and dev.reproducible
    # without the host's press an emulator draws its own, as hardware has a real finger
    with open_backend(max_emulator.url, simulate_press=False) as dev:
        assert not dev.reproducible
    with pytest.raises(DeviceError, match="no device backend 'mylab'.*serial, simulated"):
        open_backend("mylab://bench-3")
    with pytest.raises(DeviceError, match="SCHEME://"):
        open_backend("/dev/ttyACM0")


def test_entry_points_name_both_backends():
    from importlib.metadata import entry_points

    from psychoclick.device.backends import BUILTIN, GROUP, find_backend

    names = {ep.name: ep.value for ep in entry_points(group=GROUP)}
    assert names == BUILTIN
    assert find_backend("serial").__name__ == "open_serial"


def test_a_plate_that_differs_from_the_devices_is_refused(max_emulator):
    from dataclasses import replace

    from psychoclick.physics.plate import PlateParameters

    paper = PlateParameters()
    other = replace(paper, bending=replace(paper.bending, resonance_hz=34_000.0))
    with pytest.raises(DeviceError, match=r"bending.resonance_hz is 34100 on the device, 34000"):
        SerialDevice(url=max_emulator.url, plate=other)
