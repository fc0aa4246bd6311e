"""Finding a device backend by URL: the ``psychoclick.backends`` entry-point group.

A backend is named by its URL's scheme: ``None`` or ``"simulated"`` is the in-process
simulation; ``serial:///dev/ttyACM0``, ``socket://HOST:PORT`` and the other pyserial URL
schemes (``loop://``, ``rfc2217://``, ``spy://``) are the ``serial`` backend; any other
scheme ``NAME://...`` is the entry point ``NAME`` of the group, so a lab ships its own
backend as a package declaring, in its pyproject.toml::

    [project.entry-points."psychoclick.backends"]
    mylab = "mylab_device:open_device"

An entry point is a callable ``(url, *, plate, finger, **options) -> DeviceBackend``
(:mod:`psychoclick.device.backend`: derive the backend from ``BackendBase`` and check it
with :func:`psychoclick.device.check_backend`); what it returns is refused in one line
unless it has every member of the contract. psychoclick's own two are also found when
the package runs from a source tree without its installed metadata; a lab's entry point
may not reuse their names.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from importlib.metadata import entry_points
from urllib.parse import urlsplit

from psychoclick.errors import DeviceError

GROUP = "psychoclick.backends"
#: URL schemes pyserial opens itself (serial.serial_for_url), plus ``serial``
SERIAL_SCHEMES = ("serial", "socket", "loop", "rfc2217", "spy", "alt", "hwgrep", "cp2110")
BUILTIN = {"simulated": "psychoclick.device.backends:open_simulated",
           "serial": "psychoclick.device.serial_backend:open_serial"}


def open_simulated(url: str | None = None, *, plate=None, finger=None, **options):
    """The ``simulated`` entry point: a :class:`~psychoclick.device.simulated.SimulatedDevice`."""
    from psychoclick.device.simulated import SimulatedDevice
    from psychoclick.physics.finger import FingerLoad
    from psychoclick.physics.plate import PlateParameters

    return SimulatedDevice(plate=plate or PlateParameters(), finger=finger or FingerLoad(),
                           **options)


def backend_name(url: str | None) -> str:
    """The backend a URL names (module docstring)."""
    if url is None or url in ("simulated", "simulated://"):
        return "simulated"
    scheme = urlsplit(url).scheme
    if not scheme:
        raise DeviceError(f"a device URL is SCHEME://..., e.g. socket://127.0.0.1:40123 or "
                          f"serial:///dev/ttyACM0 (got {url!r})")
    return "serial" if scheme in SERIAL_SCHEMES else scheme


def find_backend(name: str) -> Callable:
    """The factory of backend ``name`` (DeviceError listing the known ones if none)."""
    found = {ep.name: ep for ep in entry_points(group=GROUP)}
    if name in found:
        ep = found[name]
        if name in BUILTIN and ep.value != BUILTIN[name]:
            raise DeviceError(f"the backend name {name!r} is psychoclick's own; the entry point "
                              f"{ep.value} must use another name")
        try:
            return ep.load()
        except Exception as exc:
            raise DeviceError(f"backend {name!r} ({ep.value}) cannot be loaded: {exc}") from exc
    if name in BUILTIN:
        module, _, attr = BUILTIN[name].partition(":")
        return getattr(import_module(module), attr)
    known = ", ".join(sorted(set(found) | set(BUILTIN)))
    raise DeviceError(f"no device backend {name!r} (known: {known}; a package adds one in the "
                      f"entry-point group {GROUP!r})")


def open_backend(url: str | None, *, plate=None, finger=None, **options):
    """The device a URL names, open and ready: ``None`` or ``"simulated"`` ->
    SimulatedDevice(plate, finger); a serial or socket URL -> SerialDevice (``plate``: the
    protocol's, checked against the device's stored one; ``finger``: the controller's
    finger model); another scheme -> that entry point. ``options`` go to the backend (e.g.
    ``timeout_s`` for the serial one)."""
    from psychoclick.device.backend import require_backend

    name = backend_name(url)
    factory = find_backend(name)
    try:
        backend = factory(url, plate=plate, finger=finger, **options)
    except DeviceError:
        raise
    except Exception as exc:  # a lab's factory: its failure is the device's, in one line
        text = " ".join(str(exc).split())[:300]
        raise DeviceError(f"the device backend {name!r} cannot open {url}: "
                          f"{type(exc).__name__}" + (f": {text}" if text else "")) from exc
    require_backend(backend, f"the device backend {name!r}")
    return backend
