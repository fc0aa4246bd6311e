"""Every DeviceBackend passes the same checks (issue 14, item 4; issue 27, item 3): the
conformance check a lab runs on its own backend, psychoclick.device.check_backend, on the
in-process simulation, the serial backend talking to ``psychoclick emulate --speed max`` on
127.0.0.1 (given the host's press: reproducible; drawing its own, as hardware with a real
finger: not), and a lab's backend derived from BackendBase; and the paper's trials through
the wire equal the in-process ones, every trace, event and feature bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from support import HANG_S

from psychoclick.device import check_backend
from psychoclick.device.backend import DeviceBackend, TrialResult
from psychoclick.device.backends import open_backend
from psychoclick.device.press_model import PressProfile
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.errors import DeviceError

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
TRACES = ("force_n", "force_true_n", "u_m_s", "v_v", "state", "setpoints_m_s",
          "friction_coefficient", "lateral_force_n")


@pytest.fixture(params=["simulated", "serial", "serial, own press", "lab"])
def backend(request):
    """A fresh backend of one kind, and whether it says it is reproducible."""
    if request.param == "simulated":
        return SimulatedDevice(), True
    if request.param == "lab":
        from device.lab_device import BenchRig

        return BenchRig("bench://rig"), True
    url = request.getfixturevalue("max_emulator").url
    own = request.param == "serial, own press"
    return SerialDevice(url=url, simulate_press=not own), not own


def test_backend_conformance(backend):
    """check_backend: members, seeded reset, run_trial and run_batch results (shapes,
    float32 traces, events in order and those of the force, the features of the traces),
    the claims of reproducible, close and the context manager, errors as DeviceError."""
    dev, reproducible = backend
    assert isinstance(dev, DeviceBackend)
    report = check_backend(dev)
    assert report.reproducible is reproducible
    assert report.trials == (12 if reproducible else 6)  # presses, on hardware
    assert report.checks == ("members", "reset", "run_trial", "run_batch",
                             *(("reproducible",) if reproducible else ()), "close",
                             "context manager")
    # check_backend leaves it closed; reset reopens
    with pytest.raises(DeviceError, match="closed"):
        dev.run_trial(TrialSpec(condition=C1), PRESS, seed=1)
    dev.reset(seed=0)
    r = dev.run_trial(TrialSpec(condition=C1), PRESS, seed=3)
    assert isinstance(r, TrialResult) and r.sample_period_s == 1e-4 and r.seed == 3
    df = r.to_pandas()
    assert {"t_s", "force_n", "state", "u_bq_m_s", "v_bq_v", "ref_bq_m_s",
            "friction_coefficient", "lateral_force_n"} <= set(df.columns)
    assert len(df) == r.force_n.size
    dev.close()


def _paper_trials(n: int):
    from psychoclick.experiment.protocol import load_protocol
    from psychoclick.experiment.study import participants, trial_draws

    study = load_protocol("protocols/paper.yaml").study()
    draws = [d for p in participants(study)[:2] for d in trial_draws(study, p)][:n]
    return [d.spec for d in draws], [d.press for d in draws], [d.device_seed for d in draws]


def test_paper_trials_through_the_emulator_equal_the_simulation(max_emulator):
    """The wire delivers float32 traces, and the in-process simulation keeps its traces at
    float32 and computes friction, tangential force and features from them: the same
    numbers, bit for bit."""
    specs, presses, seeds = _paper_trials(20)
    assert {s.condition.name for s in specs} == {"C0", "C1", "C2"}
    expected = SimulatedDevice().run_batch(specs, presses, seeds)
    with open_backend(max_emulator.url) as dev:
        got = dev.run_batch(specs, presses, seeds)
    for e, g in zip(expected, got, strict=True):
        assert g.spec == e.spec and g.seed == e.seed and g.press == e.press
        assert g.events == e.events and g.features == e.features
        assert g.peak_force_n == e.peak_force_n
        for name in TRACES:
            a, b = getattr(g, name), getattr(e, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert g.equals(e)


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
