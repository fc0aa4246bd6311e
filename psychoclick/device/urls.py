"""Device URLs, checked without opening anything (:func:`check_device_url`).

``psychoclick run --device URL`` must refuse a URL it cannot open before it creates a
session directory; ``validate`` must refuse the same ones. This module is the one
definition of what a device URL may be, used by both and by the serial backend when it
opens a port (:func:`serial_options`), so the three never disagree:

* none, ``simulated``: the in-process simulation;
* ``serial:///path/to/port[?baudrate=N&rtscts=B&dsrdtr=B]``: a serial port (USB CDC);
  ``baudrate`` a positive integer, ``rtscts`` / ``dsrdtr`` one of 0, 1, true, false, yes,
  no; each at most once;
* ``socket://HOST:PORT[?logging=LEVEL]``: TCP (an emulator, a bridge); HOST and PORT
  (1-65535) given;
* ``rfc2217://HOST:PORT[?...]``, ``spy://``, ``alt://``, ``hwgrep://``, ``cp2110://``:
  pyserial's other URLs, as pyserial parses them (``loop://`` is refused: it is pyserial's
  loopback, no device answers);
* ``NAME://...``: a lab's backend, the entry point NAME of ``psychoclick.backends``
  (found by name, not loaded).

Messages are one line: ``'socket://127.0.0.1' must give a port in [1, 65535]: socket://HOST:PORT``.
"""

from __future__ import annotations

from urllib.parse import SplitResult, parse_qsl, urlsplit

from psychoclick.errors import DeviceError

#: keys a ``serial://`` URL's query may set (pyserial.Serial keyword arguments)
SERIAL_KEYS = ("baudrate", "rtscts", "dsrdtr")
_BOOLEANS = {"1": True, "true": True, "yes": True, "0": False, "false": False, "no": False}
#: pyserial's socket:// option and its values
_SOCKET_LOGGING = ("debug", "info", "warning", "error")


def check_device_url(url: str | None) -> None:
    """None if ``psychoclick run --device URL`` can try to open ``url``; else a one-line
    :class:`~psychoclick.errors.DeviceError` saying what is wrong. Opens nothing, loads no
    backend (a lab's entry point is found by name)."""
    from psychoclick.device.backends import backend_name

    if url is None:
        return
    _printable(url)
    _split_any(url)  # backend_name's urlsplit raises ValueError on some text
    name = backend_name(url)
    if name == "simulated":
        return
    if name != "serial":
        _known_backend(name, url)
        return
    parts = _split(url)
    if parts.scheme == "loop":
        raise DeviceError(f"{url!r} is pyserial's loopback: no device answers there (a device "
                          f"is serial:///dev/ttyACM0 or socket://127.0.0.1:PORT)")
    serial_options(url)


def serial_options(url: str) -> dict:
    """The pyserial keyword arguments of a ``serial://`` URL (``{}`` for the others), after
    checking the URL as :func:`check_device_url` does (``loop://`` allowed: the tests use
    it). DeviceError if it is malformed."""
    _printable(url)
    parts = _split(url)
    scheme = parts.scheme
    if parts.fragment:
        raise DeviceError(f"a device URL has no '#' part (got {url!r})")
    if scheme == "serial":
        if parts.netloc or not parts.path.startswith("/") or parts.path == "/":
            raise DeviceError(f"a serial URL is serial:///path/to/port (got {url!r})")
        return _serial_query(url, parts)
    if scheme in ("socket", "rfc2217"):
        _host_port(url, parts)
    if scheme == "socket":
        for key, value in _query(url, parts):
            if key != "logging" or value not in _SOCKET_LOGGING:
                raise DeviceError(f"a socket URL takes only ?logging={'|'.join(_SOCKET_LOGGING)}"
                                  f" (got {key}={value!r} in {url!r})")
        return {}
    if scheme != "loop":
        _pyserial_parse(url)
    return {}


def _printable(url: str) -> None:
    if not isinstance(url, str) or not url.isprintable() or any(c.isspace() for c in url):
        raise DeviceError(f"a device URL is one word of printable characters (got {url!r})")


def _split_any(url: str) -> SplitResult:
    try:
        return urlsplit(url)
    except ValueError as exc:  # e.g. an unclosed '[' of an IPv6 host
        raise DeviceError(f"{url!r} is not a URL ({exc})") from exc


def _split(url: str) -> SplitResult:
    parts = _split_any(url)
    if not url.startswith(f"{parts.scheme}://"):
        raise DeviceError(f"a device URL is SCHEME://..., e.g. socket://127.0.0.1:40123 or "
                          f"serial:///dev/ttyACM0 (got {url!r})")
    return parts


def _query(url: str, parts: SplitResult) -> list[tuple[str, str]]:
    try:
        pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
    except ValueError as exc:
        raise DeviceError(f"the query of {url!r} is not KEY=VALUE&... ({exc})") from exc
    keys = [k for k, _ in pairs]
    for k in keys:
        if keys.count(k) > 1:
            raise DeviceError(f"option {k!r} is given {keys.count(k)} times in {url!r}")
    return pairs


def _serial_query(url: str, parts: SplitResult) -> dict:
    options: dict = {}
    for key, value in _query(url, parts):
        if key not in SERIAL_KEYS:
            raise DeviceError(f"unknown serial URL option {key!r} in {url!r} (known: "
                              f"{', '.join(SERIAL_KEYS)})")
        if key == "baudrate":
            if not (value.isdigit() and int(value) > 0):
                raise DeviceError(f"'baudrate' must be a positive integer (got baudrate="
                                  f"{value!r} in {url!r})")
            options[key] = int(value)
        else:
            if value.lower() not in _BOOLEANS:
                raise DeviceError(f"'{key}' must be one of {', '.join(_BOOLEANS)} (got "
                                  f"{key}={value!r} in {url!r})")
            options[key] = _BOOLEANS[value.lower()]
    return options


def _host_port(url: str, parts: SplitResult) -> None:
    form = f"{parts.scheme}://HOST:PORT"
    try:
        port = parts.port
    except ValueError as exc:  # not a number, or beyond 65535
        raise DeviceError(f"{url!r} must have a port in [1, 65535]: {form} ({exc})") from exc
    if not parts.hostname:
        raise DeviceError(f"{url!r} must give a host: {form}")
    if port is None or not 1 <= port <= 65535:
        raise DeviceError(f"{url!r} must give a port in [1, 65535]: {form}")
    if parts.username is not None or parts.path not in ("", "/"):
        raise DeviceError(f"{url!r} must be {form} and nothing else but a query")


def _pyserial_parse(url: str) -> None:
    """pyserial's own parsing of its other URL schemes, without opening the port."""
    import serial

    try:
        port = serial.serial_for_url(url, do_not_open=True)
        if hasattr(port, "from_url"):
            port.from_url(url)
    except Exception as exc:  # noqa: BLE001 - pyserial's parsers raise what they raise
        raise DeviceError(f"{url!r} is not a URL pyserial opens ({str(exc) or type(exc).__name__})"
                          ) from exc


def _known_backend(name: str, url: str) -> None:
    from importlib.metadata import entry_points

    from psychoclick.device.backends import BUILTIN, GROUP

    found = {ep.name for ep in entry_points(group=GROUP)}
    if name not in found | set(BUILTIN):
        known = ", ".join(sorted(found | set(BUILTIN)))
        raise DeviceError(f"no device backend {name!r} for {url!r} (known: {known}; a package "
                          f"adds one in the entry-point group {GROUP!r})")
