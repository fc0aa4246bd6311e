"""The firmware's device on a clock the test sets (the shared library, host/testlib.c): the
250 ms heartbeat, the 100 ms partial-frame timeout, and the ERRORs a trial ends with that no
link fault causes (sensor, internal, overrun, tx_overflow), each followed by the trial's
SUMMARY (aborted) counting the samples that streamed."""

from __future__ import annotations

import numpy as np
import pytest

from psychoclick.device import wire
from psychoclick.device.serial_backend import configure_message
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.physics.finger import FingerLoad

CAPS = (wire.CAP_SIMULATION | wire.CAP_LIVE_SETPOINT | wire.CAP_OPEN_LOOP
        | wire.CAP_SETPOINT_CHANNEL)


class LibDevice:
    """The device of the shared library, driven by hand: frames in, ticks, polls, frames out."""

    def __init__(self, lib):
        self.lib = lib
        lib.fw_dev_init(CAPS)
        self.seq = 0
        self.reader = wire.FrameReader()
        self.ms = 0

    def at(self, ms: int) -> None:
        self.ms = ms
        self.lib.fw_dev_set_ms(ms)

    def raw(self, data: bytes) -> None:
        assert self.lib.fw_dev_rx(data, len(data)) == len(data)

    def send(self, msg) -> int:
        seq, self.seq = self.seq, (self.seq + 1) & 0xFFFF
        self.raw(wire.encode_frame(msg.TYPE, seq, msg.pack()))
        return seq

    def frames(self, polls: int = 8) -> list:
        out = np.empty(1 << 16, np.uint8)
        msgs = []
        for _ in range(polls):
            self.lib.fw_dev_poll()
            n = self.lib.fw_dev_tx(out, out.size)
            for body in self.reader.feed(out[:n].tobytes()):
                t, _, payload = wire.decode_frame(body)
                msgs.append(wire.decode_message(t, payload))
        return msgs

    def answers(self, polls: int = 8) -> list:
        """The frames but the stream's."""
        return [m for m in self.frames(polls) if not isinstance(m, wire.Samples | wire.Event)]

    def open(self) -> None:
        self.send(wire.Hello())
        self.seq = 1
        assert isinstance(self.answers()[0], wire.HelloInfo)

    def arm(self, max_samples: int = 1000, **faults) -> None:
        cfg = configure_message(TrialSpec(condition=C1), FingerLoad(), sample_period_s=1e-4,
                                channels=wire.CH_FORCE | wire.CH_VELOCITY, decimation=1,
                                samples_per_frame=20, tail_samples=wire.NO_LIMIT,
                                max_samples=max_samples)
        for m in (cfg, wire.Arm(trial_id=7)):
            self.send(m)
        assert [type(m) for m in self.answers()] == [wire.Ack, wire.Ack]

    def run(self, ticks: int, *, poll: bool = True) -> list:
        """Periods of the tick, as a timer interrupt runs them (whether or not the main loop
        keeps up), polling between them unless told not to."""
        got = []
        for _ in range(ticks):
            self.lib.fw_dev_tick()
            if poll:
                got += self.frames(1)
        return got + self.frames()


@pytest.fixture
def dev(lib):
    d = LibDevice(lib)
    yield d
    lib.fw_dev_sensor_fault_at(0xFFFFFFFF)
    lib.fw_dev_velocity_fault_at(0xFFFFFFFF)


def test_heartbeats_every_250_ms_while_a_session_is_open_and_no_trial_streams(dev):
    dev.at(1000)
    assert dev.answers() == []  # before HELLO: nothing of its own
    dev.open()
    beats = []
    for ms in range(1000, 2001, 10):
        dev.at(ms)
        beats += [(ms, m.state) for m in dev.answers() if isinstance(m, wire.Heartbeat)]
    assert [ms for ms, _ in beats] == [1250, 1500, 1750, 2000]
    assert {s for _, s in beats} == {wire.STATE_IDLE}
    dev.arm(max_samples=500)
    dev.at(2600)  # streaming: the SAMPLES frames are the heartbeat
    got = dev.run(100)
    assert not any(isinstance(m, wire.Heartbeat) for m in got)
    got = dev.run(450)
    assert isinstance(got[-1], wire.Summary)
    dev.at(2849)
    assert dev.answers() == []
    dev.at(2850)
    [beat] = dev.answers()
    assert beat.state == wire.STATE_CONFIGURED and beat.token == 0


def test_a_torn_frame_is_discarded_100_ms_after_its_last_byte(dev):
    dev.open()
    ping = wire.encode_frame(wire.PING, 1, wire.Ping(token=5).pack())
    dev.raw(ping[:7])
    dev.frames()
    dev.at(50)
    dev.frames()
    dev.raw(ping)  # its leading END ends the torn frame: a CRC error, then the PING
    got = dev.answers()
    assert [type(m) for m in got] == [wire.Error, wire.Heartbeat] and got[0].name in (
        "crc", "bad_length")
    dev.seq = 2
    dev.raw(wire.encode_frame(wire.PING, 2, wire.Ping(token=6).pack())[:7])
    dev.frames()
    dev.at(151)  # 101 ms later: gone
    dev.frames()
    dev.send(wire.Ping(token=6))
    [beat] = dev.answers()
    assert isinstance(beat, wire.Heartbeat) and beat.token == 6


@pytest.mark.parametrize("fault, code, text", [
    ("sensor", "sensor", "the force sensor failed at sample 40"),
    ("velocity", "internal", "the velocity readings at sample 40 are not finite: the drive "
                             "was stopped"),
    ("lost", "overrun", "the control loop missed a 100 us period at sample 40 (a period was "
                        "lost)"),
])
def test_a_failing_sensor_or_a_lost_period_ends_the_trial(dev, lib, fault, code, text):
    dev.open()
    if fault == "sensor":
        lib.fw_dev_sensor_fault_at(40)
    elif fault == "velocity":
        lib.fw_dev_velocity_fault_at(40)
    dev.arm()
    got = dev.run(40)
    if fault == "lost":
        lib.fw_dev_tick_lost()
    got += dev.run(10)
    samples = sum(m.values.shape[0] for m in got if isinstance(m, wire.Samples))
    err, summary = [m for m in got if isinstance(m, wire.Error | wire.Summary)]
    assert (err.name, err.text, err.ref_seq) == (code, text, 0)
    assert summary.end_reason == wire.END_ABORTED and summary.n_samples == samples == 40


def test_a_link_that_does_not_drain_is_tx_overflow(dev):
    """The tick queues a record every period; if the main loop cannot send them (here: it
    does not run), the ring fills and the trial ends with what streamed."""
    dev.open()
    dev.arm()
    got = dev.run(300, poll=False)
    err, summary = [m for m in got if isinstance(m, wire.Error | wire.Summary)]
    samples = sum(m.values.shape[0] for m in got if isinstance(m, wire.Samples))
    assert err.name == "tx_overflow" and "the link did not drain" in err.text
    assert summary.end_reason == wire.END_ABORTED and summary.n_samples == samples == 256
