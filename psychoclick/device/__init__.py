"""The device layer: backends (simulated, serial, a lab's own), the wire protocol, the click
logic and the tactile model.

``psychoclick.device.check_backend`` (:mod:`psychoclick.device.conformance`) is the check a
lab runs on its own backend; it is loaded on first use, so importing a module of this
package (e.g. :mod:`psychoclick.device.urls`) loads no numerical library.
"""

_LAZY = {"check_backend": "psychoclick.device.conformance",
         "BackendCheckError": "psychoclick.device.conformance",
         "BackendReport": "psychoclick.device.conformance",
         "BackendBase": "psychoclick.device.backend",
         "DeviceBackend": "psychoclick.device.backend"}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'psychoclick.device' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
