"""The device is untrusted input (issue 23, item 6): a fake device (device/fake_device.py,
a script on 127.0.0.1) breaks one rule of docs/wire-protocol.md per case, and the host
fails that trial in one line naming the value and the rule, before anything of it exists;
its next trial runs as in the simulation. A device that never sends its SUMMARY or never
ends its trial is sent ABORT and fails within max_samples."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from device.fake_device import (
    FakeDevice,
    Raw,
    map_column,
    samples,
    set_value,
    summary,
    with_summary,
    without,
)
from support import HANG_S

from psychoclick.device import wire
from psychoclick.device.press_model import PressProfile
from psychoclick.device.ranges import DeviceDataError
from psychoclick.device.serial_backend import SerialDevice
from psychoclick.device.simulated import SimulatedDevice
from psychoclick.device.stream_checks import check_events
from psychoclick.device.trial_spec import C1, TrialSpec
from psychoclick.errors import DeviceError

PRESS = PressProfile(peak_force_n=1.5, press_rate_n_s=5.0, hold_s=0.3, release_rate_n_s=8.0)
SPEC = TrialSpec(condition=C1)
NAN, INF = math.nan, math.inf
# record columns of the emulator's stream (0x17): force, U_Bd..U_Lq, V_Bd..V_Lq, true force
FORCE, U_BD, U_BQ, U_LD, U_LQ, V_BD, V_BQ, V_LD, V_LQ, TRUE = range(10)


def _f1(t):
    return t.events[wire.EV_F1]


def _nan_force(fr, t):
    return set_value(fr, 5012, FORCE, NAN)


def _two(fr, t, a, b, k, va, vb):
    set_value(fr, k, a, va)
    return set_value(fr, k, b, vb)


def _offset_after_f1(fr, t):
    return map_column(fr, FORCE, lambda x: x - 5.0, from_sample=_f1(t) + 1)


def _release_after_the_end(fr, t):
    """A release EVENT and SUMMARY past n_samples (decimated: the last record covers it)."""
    k = t.n + 1
    fr = [f for f in fr if not (isinstance(f, wire.Event) and f.kind == wire.EV_RELEASE)]
    s = summary(fr)
    return [*without(fr, wire.Summary),
            wire.Event(trial_id=t.trial_id, sample_index=k, kind=wire.EV_RELEASE),
            replace(s, k_release=k, flags=0)]


def _event_first(kind):
    def fault(fr, t):
        ev = next(f for f in fr if isinstance(f, wire.Event) and f.kind == kind)
        rest = [f for f in fr if f is not ev]
        return [rest[0], ev, *rest[1:]]
    return fault


def _events_swapped(fr, t):
    evs = [f for f in fr if isinstance(f, wire.Event)]
    body = [f for f in without(fr, wire.Event) if not isinstance(f, wire.Summary)]
    return [*body, evs[1], evs[0], *evs[2:], summary(fr)]


def _extra_event(ev_kind, ref_seq=0):
    def fault(fr, t):
        k = t.events.get(ev_kind, 10) if ev_kind != wire.EV_SETPOINT_APPLIED else 10
        return [*fr[:-1], wire.Event(trial_id=t.trial_id, sample_index=k, kind=ev_kind,
                                     ref_seq=ref_seq), fr[-1]]
    return fault


def _then_heartbeats(fr, t):
    beat = wire.Heartbeat(token=0, uptime_ms=0, state=2)
    return itertools.chain(without(fr, wire.Summary), itertools.repeat(beat))


def _never_ends(fr, t):
    """Samples on and on past max_samples, never a SUMMARY."""
    last = samples(fr)[-1]

    def more():
        k = last.first_sample
        while True:
            k += last.values.shape[0] * last.stride
            yield replace(last, first_sample=k)
    return itertools.chain(without(fr, wire.Summary), more())


def _oversized(fr, t):
    payload = wire.Samples.payload(t.trial_id, 0, 1, t.cfg.channels,
                                   np.zeros((105, 10), "<f4"))
    return [Raw(wire.SAMPLES, payload)]


def _drop_frame(i):
    def fault(fr, t):
        s = samples(fr)[i]
        return [f for f in fr if f is not s]
    return fault


def _frame_of_trial(fr, t):
    s = samples(fr)[3]
    return [replace(f, trial_id=t.trial_id + 1) if f is s else f for f in fr]


def _empty_frame(fr, t):
    s = samples(fr)[0]
    return [replace(s, values=s.values[:0]), *fr]


def _longer_summary(fr, t):
    return [*fr[:-1], Raw(wire.SUMMARY, fr[-1].pack() + b"more")]


def _error_text(fr, t):
    return [fr[0], Raw(wire.ERROR, wire.Error(code=10, text="strain gauge\nbroken").pack())]


CASES = {
    # values: finite, within the sensor's and the actuator's ranges
    "nan force": (_nan_force, r"force at sample 5012 is nan N: must be finite$"),
    "inf velocity": (lambda fr, t: set_value(fr, 300, U_BQ, INF),
                     r"U_Bq at sample 300 is inf m/s: must be finite$"),
    "1e30 N": (lambda fr, t: set_value(fr, 7000, FORCE, 1e30),
               r"force at sample 7000 is 1e\+30 N: must be in \[-10, 1000\] N \(the force "
               r"sensor's range\)$"),
    "true force below 0": (lambda fr, t: set_value(fr, 100, TRUE, -1.0),
                           r"true_force at sample 100 is -1 N: must be in \[0, 1000\] N"),
    "voltage over the limit": (
        lambda fr, t: _two(fr, t, V_BD, V_BQ, _f1(t) + 100, 0.0, 200.0),
        r"voltage \|V_B\| at sample \d+ is 200 V: must be at most voltage_limit_v = 150 V "
        r"\(the actuator's limit\)$"),
    "velocity the plate cannot reach": (
        lambda fr, t: _two(fr, t, U_LD, U_LQ, _f1(t) + 100, 50.0, 0.0),
        r"velocity \|U_L\| at sample \d+ is 50 m/s: must be at most 2 x gain x "
        r"voltage_limit_v = 12 m/s \(what the plate can reach\)$"),
    # events against the force streamed
    "force offset by -5 N after f1": (
        _offset_after_f1,
        r"event f2 at sample \d+ disagrees with the force streamed, which crosses f2_n = "
        r"0.7 N for 2 readings nowhere$"),
    "f1 where the force does not cross": (
        lambda fr, t: with_summary(
            [replace(f, sample_index=f.sample_index - 40)
             if isinstance(f, wire.Event) and f.kind == wire.EV_F1 else f for f in fr],
            k_f1=_f1(t) - 40),
        r"event f1 at sample \d+ disagrees with the force streamed, which crosses f1_n = "
        r"0.4 N for 2 readings at sample \d+$"),
    # the summary against its own events and the samples
    "flags contradict the events": (
        lambda fr, t: with_summary(fr, flags=2),
        r"SUMMARY flags 0x2 contradict its events \(k_f1 \d+, k_f2 \d+, k_release \d+\): "
        r"must be 0x0$"),
    "n_samples not the samples streamed": (
        lambda fr, t: with_summary(fr, n_samples=t.n - 1),
        r"SUMMARY n_samples is 13640, but 13641 record\(s\) of stride 1 arrived: n_samples "
        r"must be 13641$"),
    "end reason aborted": (lambda fr, t: with_summary(fr, end_reason=wire.END_ABORTED),
                           r"SUMMARY end reason aborted: the device ended the trial itself"),
    "end reason max_samples before it": (
        lambda fr, t: with_summary(fr, end_reason=wire.END_MAX_SAMPLES),
        r"SUMMARY end reason max_samples with n_samples 13641: must be max_samples = 300000$"),
    "end reason release + tail with no tail": (
        lambda fr, t: with_summary(fr, end_reason=wire.END_RELEASED),
        r"SUMMARY end reason release \+ tail with n_samples 13641: must be k_release \+ 1 \+ "
        r"tail_samples$"),
    "busy figure nan": (lambda fr, t: with_summary(fr, busy_mean_us=NAN),
                        r"SUMMARY busy_mean_us is nan: must be finite and >= 0$"),
    # events in order, each once, after their sample, before the trial's end
    "f1 before its sample": (_event_first(wire.EV_F1),
                             r"event f1 at sample \d+ arrived before its sample \(100 "
                             r"streamed\): an EVENT follows the SAMPLES frame that holds it$"),
    "f2 before f1": (_events_swapped, r"event f2 at sample \d+ before any f1$"),
    "f1 twice": (_extra_event(wire.EV_F1), r"event f1 twice \(samples \d+ and \d+\): each "
                                           r"fires once per trial$"),
    "setpoint_applied unasked": (_extra_event(wire.EV_SETPOINT_APPLIED),
                                 r"an EVENT of kind 4 \(setpoint_applied: the host sent no "
                                 r"SETPOINT\): must be 1 \(f1\), 2 \(f2\) or 3 \(release\)$"),
    # frames
    "a frame over 4096 bytes": (_oversized,
                                r"a frame of 4224 bytes: frame bodies must be at most 4096 "
                                r"bytes$"),
    "a SUMMARY 4 bytes too long": (_longer_summary, r"Summary has 44 payload bytes, not 40$"),
    "an unknown message type": (lambda fr, t: [fr[0], Raw(0x90, b"")],
                                r"unknown message type 0x90$"),
    "a hole in the samples": (_drop_frame(10),
                              r"samples out of order: expected sample 1000 \(stride 1, "
                              r"channels 0x17\), got 1100"),
    "a frame of another trial": (_frame_of_trial,
                                 r"a Samples of trial 2 arrived during trial 1$"),
    "an empty SAMPLES frame": (_empty_frame, r"a SAMPLES frame of 0 records: must hold 1 to "
                                             r"samples_per_frame = 100$"),
    "a second ACK of ARM": (lambda fr, t: [wire.Ack(acked_seq=2, acked_type=wire.ARM), *fr],
                            r"an ACK of frame 2 during the trial: each command has one "
                            r"answer"),
    "an ERROR with a line break": (_error_text,
                                   r"the device reported sensor: strain gauge\\nbroken$"),
    # bounded waits
    "no SUMMARY, then silence": (lambda fr, t: without(fr, wire.Summary),
                                 r"the device stalled: no frame for 0.5 s$"),
    "no SUMMARY, heartbeats forever": (_then_heartbeats,
                                       r"the device stalled: no samples for 0.5 s \(only "
                                       r"HEARTBEAT; ABORT sent\)$"),
}


def _one_line(exc, url: str, pattern: str, after=r"\(after \d+ sample\(s\)\)") -> None:
    import re

    text = str(exc)
    assert "\n" not in text, text
    head = rf"^{re.escape(url)}: trial 1: "
    assert re.match(head, text), text
    body = re.sub(head, "", text)
    body = re.sub(rf" {after}$", "", body)
    assert re.search(pattern, body), (pattern, body)


@pytest.fixture(scope="module")
def expected():
    return SimulatedDevice().run_trial(SPEC, PRESS, seed=1)


@pytest.mark.parametrize("case", list(CASES))
def test_a_device_that_breaks_a_rule_fails_its_trial_in_one_line(case, expected):
    fault, pattern = CASES[case]
    # the link's stall limit is what a stall case tests; elsewhere a hang guard
    stall_s = 0.5 if "stalled" in pattern else HANG_S
    with FakeDevice(faults={1: fault}) as fake, SerialDevice(url=fake.url,
                                                             timeout_s=stall_s) as dev:
        with pytest.raises(DeviceError) as exc:
            dev.run_trial(SPEC, PRESS, seed=1)
        _one_line(exc.value, fake.url, pattern)
        # the next trial reconnects and is the simulation's
        again = dev.run_trial(SPEC, PRESS, seed=1)
        assert again.events == expected.events
        assert np.array_equal(again.u_m_s, expected.u_m_s.astype(np.float32).astype(float))
    if "ABORT" in pattern:
        assert wire.ABORT in fake.received


def test_a_device_that_never_ends_its_trial_is_aborted_at_max_samples():
    # timeout_s is behaviour here, not a hang guard: the host waits that long for the ACK
    # of its ABORT, which this device never sends (at HANG_S the test took 600 s)
    with FakeDevice(faults={1: _never_ends}) as fake, SerialDevice(
            url=fake.url, timeout_s=5.0, max_trial_s=0.5) as dev:
        with pytest.raises(DeviceDataError) as exc:
            dev.run_trial(SPEC, PRESS, seed=1)
        _one_line(exc.value, fake.url, r"the device streamed past max_samples = 5000 samples "
                                       r"\(ABORT sent\)$")
        assert str(exc.value).endswith("(after 5000 sample(s))")
    assert wire.ABORT in fake.received


def test_a_device_that_sends_no_summary_after_max_samples_is_aborted():
    with FakeDevice(faults={1: lambda fr, t: without(fr, wire.Summary)}) as fake, SerialDevice(
            url=fake.url, timeout_s=0.5, max_trial_s=0.5) as dev:
        with pytest.raises(DeviceDataError) as exc:
            dev.run_trial(SPEC, PRESS, seed=1)
        _one_line(exc.value, fake.url, r"no SUMMARY within 0.5 s of sample 5000, the last "
                                       r"that max_samples allows \(ABORT sent\)$")
    assert wire.ABORT in fake.received


def test_a_release_after_the_trials_end_is_refused():
    """Decimated by 5, the last record covers samples past n_samples: an event there is
    after the trial's end."""
    with FakeDevice(faults={1: _release_after_the_end}) as fake, SerialDevice(
            url=fake.url, timeout_s=HANG_S, decimation=5) as dev:
        with pytest.raises(DeviceDataError) as exc:
            dev.run_trial(SPEC, PRESS, seed=1)
        _one_line(exc.value, fake.url, r"event release at sample 13642 lies after the trial's "
                                       r"end \(n_samples = 13641\)$")


def test_press_over_only_from_an_emulator():
    # without capability simulation the host configures as for hardware (tail 0.1 s, no
    # SIM_TRIAL): the fake's trial ends at release + tail, and "press over" is a lie
    caps = wire.CAP_LIVE_SETPOINT | wire.CAP_OPEN_LOOP
    with FakeDevice(hello={"capabilities": caps},
                    faults={1: lambda fr, t: with_summary(fr, end_reason=wire.END_PRESS_OVER)}
                    ) as fake, SerialDevice(url=fake.url, timeout_s=HANG_S) as dev:
        with pytest.raises(DeviceDataError) as exc:
            dev.run_trial(SPEC, PRESS, seed=1)
        _one_line(exc.value, fake.url, r"SUMMARY end reason press over from a device without "
                                       r"capability simulation")
        r = dev.run_trial(SPEC, PRESS, seed=1)  # a hardware trial: release + tail
        assert dev.last_summary.end_reason == wire.END_RELEASED
        assert r.force_n.size == round(r.events.t_release_s / 1e-4) + 1 + 1000


def test_a_newer_minor_may_send_longer_payloads():
    with FakeDevice(hello={"minor": wire.PROTOCOL_MINOR + 1},
                    faults={1: _longer_summary}) as fake, SerialDevice(url=fake.url) as dev:
        assert dev.run_trial(SPEC, PRESS, seed=1).events == SimulatedDevice().run_trial(
            SPEC, PRESS, seed=1).events


@pytest.mark.parametrize(("hello", "pattern"), [
    ({"seq": 5}, r"the device's HELLO_INFO carries seq 5, not 0"),
    ({"max_frame_bytes": 10}, r"max_frame_bytes 10: must be in \[64, 4096\]"),
    ({"max_frame_bytes": 9000}, r"max_frame_bytes 9000: must be in \[64, 4096\]"),
    ({"sample_rate_hz": 0}, r"sample_rate_hz 0: must be in \[1, 1000000\]"),
    ({"plate": (NAN,) * 8}, r"the device's stored plate is not a plate: 'resonance_hz' must "
                            r"be a positive finite number"),
    ({"firmware_id": "rig\x1b[2J"}, None),
])
def test_a_hello_the_host_cannot_trust_is_refused(hello, pattern):
    with FakeDevice(hello=hello) as fake:
        if pattern is None:  # shown with its control characters escaped
            with SerialDevice(url=fake.url) as dev:
                assert dev.hello.firmware_id == "rig\\x1b[2J"
            return
        with pytest.raises(DeviceDataError, match=pattern) as exc:
            SerialDevice(url=fake.url)
        assert str(exc.value).startswith(f"{fake.url}: ") and "\n" not in str(exc.value)


def test_events_within_float32_rounding_of_a_threshold_count_either_way():
    """The device compares its float64 (or ADC) readings, then rounds them for the wire: a
    reading that rounds onto the other side of a threshold must not fail a good trial."""
    near = 0.4 - 5e-10  # not past 0.4, but its float32 is
    assert near < 0.4 < float(np.float32(near))
    x = np.array([0.0, 0.3, near, 0.5, 0.8, 0.9, 0.5, 0.1, 0.1, 0.0])
    x32 = x.astype(np.float32).astype(np.float64)
    # the device read 0.5, 0.8 past f1 first: f1 at 4 (2 readings); the host's copy says 3
    check_events(x32, 4, 5, 8, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=2)
    check_events(x32, 3, 5, 8, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=2)
    with pytest.raises(DeviceDataError, match="event f1 at sample 5 disagrees"):
        check_events(x32, 5, 5, 8, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=2)
    with pytest.raises(DeviceDataError, match="no event release disagrees .* at sample 8"):
        check_events(x32, 4, 5, -1, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=2)


def test_the_events_of_click_logic_are_always_accepted_and_others_refused():
    """check_events agrees with click.detect_events on random traces, and refuses any other
    claim that no reading within float32 rounding could give."""
    from psychoclick.device import click

    rng = np.random.default_rng(7)
    for _ in range(500):
        n = int(rng.integers(1, 60))
        x = (np.cumsum(rng.normal(0, 0.15, n)) + rng.normal(0.4, 0.3)).astype(np.float32)
        x = x.astype(np.float64)
        d = int(rng.integers(1, 4))
        ev = click.detect_events(x, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=d)
        k = [-1 if v is None else v for v in (ev.k_f1, ev.k_f2, ev.k_release)]
        check_events(x, *k, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=d)
        other = list(k)
        other[int(rng.integers(3))] = int(rng.integers(-1, n))
        if other != k:
            with pytest.raises(DeviceDataError):
                check_events(x, *other, f1_n=0.4, f2_n=0.7, release_n=0.2, debounce=d)
