"""Device URLs checked without opening anything (issue 23: ``validate`` passed a serial URL
that ``run`` then refused after creating a session): :func:`check_device_url` refuses, in
one line, every URL the serial backend would refuse, and the backend refuses with the same
rules (psychoclick.device.urls is the one definition)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.device.serial_backend import open_port
from psychoclick.device.urls import check_device_url, serial_options
from psychoclick.errors import DeviceError

GOOD = [None, "simulated", "serial:///dev/ttyACM0", "serial:///dev/ttyACM0?baudrate=115200",
        "serial:///dev/ttyUSB1?baudrate=921600&rtscts=yes&dsrdtr=0",
        "socket://127.0.0.1:40123", "socket://localhost:1?logging=debug", "rfc2217://host:7000"]
BAD = [
    ("nonsense", "a device URL is SCHEME://"),
    ("serial:dev", "a device URL is SCHEME://"),
    ("serial://dev/ttyACM0", "a serial URL is serial:///path/to/port"),
    ("serial:///", "a serial URL is serial:///path/to/port"),
    ("serial:///dev/ttyACM0?speed=9", "unknown serial URL option 'speed'"),
    ("serial:///dev/ttyACM0?baudrate=fast", "'baudrate' must be a positive integer"),
    ("serial:///dev/ttyACM0?baudrate=0", "'baudrate' must be a positive integer"),
    ("serial:///dev/ttyACM0?rtscts=maybe", "'rtscts' must be one of 1, true, yes, 0, false, no"),
    ("serial:///dev/ttyACM0?baudrate=9600&baudrate=115200", "option 'baudrate' is given 2 times"),
    ("serial:///dev/ttyACM0?baudrate", "is not KEY=VALUE"),
    ("serial:///dev/ttyACM0#x", "no '#' part"),
    ("serial:///dev/tty ACM0", "one word of printable characters"),
    ("socket://127.0.0.1", "must give a port in [1, 65535]"),
    ("socket://127.0.0.1:0", "must give a port in [1, 65535]"),
    ("socket://127.0.0.1:70000", "must have a port in [1, 65535]"),
    ("socket://127.0.0.1:port", "must have a port in [1, 65535]"),
    ("socket://:40123", "must give a host"),
    ("socket://127.0.0.1:40123/path", "and nothing else but a query"),
    ("socket://127.0.0.1:40123?timeout=1", "a socket URL takes only ?logging="),
    ("rfc2217://host:7000?bogus=1", "is not a URL pyserial opens"),
    ("loop://", "pyserial's loopback: no device answers"),
    ("mylab://rig-3", "no device backend 'mylab'"),
]


@pytest.mark.parametrize("url", GOOD)
def test_urls_run_can_open_pass(url):
    check_device_url(url)


@pytest.mark.parametrize(("url", "says"), BAD)
def test_urls_run_would_refuse_are_one_line_device_errors(url, says):
    with pytest.raises(DeviceError) as exc:
        check_device_url(url)
    assert says in str(exc.value) and "\n" not in str(exc.value)
    if not url.startswith(("loop:", "mylab:")):
        # the serial backend refuses it with the same words, before opening anything
        with pytest.raises(DeviceError, match=None) as again:
            open_port(url, timeout_s=0.1)
        assert says in str(again.value)


def test_serial_options_are_pyserials_keywords():
    assert serial_options("serial:///dev/x?baudrate=9600&rtscts=TRUE&dsrdtr=no") == {
        "baudrate": 9600, "rtscts": True, "dsrdtr": False}
    assert serial_options("loop://") == {}  # the link tests use pyserial's loopback


@settings(max_examples=300, deadline=None)
@given(st.one_of(
    st.text(max_size=60),
    st.builds(lambda scheme, rest: f"{scheme}://{rest}",
              st.sampled_from(["serial", "socket", "rfc2217", "loop", "spy", "alt", "cp2110",
                               "simulated", "x"]),
              st.text(st.characters(codec="ascii"), max_size=40))))
def test_any_text_is_accepted_or_refused_in_one_line(url):
    try:
        check_device_url(url)
    except DeviceError as exc:
        assert "\n" not in str(exc)
