"""psychoclick: psychophysics experiments on a simulated ultrasonic haptic button.

The physics follows Gueorguiev-style two-mode plates as controlled in "Control of an
Ultrasonic Haptic Interface for Button Simulation" (EuroHaptics 2020).

The library's face (:mod:`psychoclick.api`), loaded on first use so that importing the
package (and ``psychoclick --help``) costs nothing::

    import psychoclick as pc
    pc.load_protocol, pc.run_session, pc.simulate_study, pc.read_session, pc.press,
    pc.report, pc.protocol_names
"""

__version__ = "0.1.0"

_API = ("PressResult", "Session", "load_protocol", "press", "protocol_names", "read_session",
        "report", "run_session", "simulate_study")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        from psychoclick import api

        return getattr(api, name)
    raise AttributeError(f"module 'psychoclick' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_API])
