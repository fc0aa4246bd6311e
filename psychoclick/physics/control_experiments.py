"""The paper's control experiments (section 3.2, Figs. 6, 8, 9, 10 and 11), reproduced.

Each experiment is a pure function of the plate and returns the traces and the metrics;
:func:`run_all` runs them all (``psychoclick control`` writes their figures and
``metrics.json``). Step sizes (ours, the paper does not state them): Fig. 6 a 20 V voltage
step; Fig. 8 a 0.6 m/s set-point step, which gives the paper's voltage shape (a spike near
100 V, then 10-15 V); Figs. 9 and 11 the paper's U_Ld = U_Bq = 0.3 m/s.

Figs. 9 and 11 are run under each controller :func:`run_all` is given, side by side: the
paper's PI as published (what the paper's figures show) and psychoclick's, which adds the
d/q decoupling and the finger-load compensation (:mod:`psychoclick.physics.controller`).
The paper reports 2 ms for both; its PI reaches that only on the main components (issue 24
item 10: its reversal settles U_Bd in 12.5 ms), ours on every component.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from psychoclick.errors import require
from psychoclick.physics.controller import ControllerSettings
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import Fidelity, LoopResult, simulate
from psychoclick.physics.plate import PAPER_DRIVE_FREQUENCY_HZ, PlateParameters
from psychoclick.physics.step_metrics import StepMetrics, step_metrics

T_STEP_S = 1e-3
OPEN_LOOP_VOLTAGE_V = 20.0
RESONANCE_STEP_M_S = 0.6
SETPOINT_M_S = 0.3
FINGER_FORCE_N = 0.7
#: time after a step from which averaged and carrier must agree within 2 % (issue 2)
FIDELITY_SKIP_S = 0.5e-3


@dataclass(frozen=True, kw_only=True)
class Experiment:
    """One run: its traces, the targets the metrics use, the step time and the metrics;
    ``fidelity`` and ``settings`` say which plate model and which controller made it (the
    figures print them; ``result.closed_loop`` False means no controller at all)."""

    name: str
    title: str
    result: LoopResult
    target: np.ndarray
    t_step_s: float
    drive_frequency_hz: float
    metrics: StepMetrics
    fidelity: Fidelity
    settings: ControllerSettings


def _steps(duration_s: float, period_s: float) -> tuple[np.ndarray, int]:
    n = int(round(duration_s / period_s))
    t = np.arange(n) * period_s
    return t, int(round(T_STEP_S / period_s))


def open_loop(plate: PlateParameters, mode: int, *, fidelity: Fidelity = "averaged",
              settings: ControllerSettings = ControllerSettings(),
        controller_plate: PlateParameters | None = None) -> Experiment:
    """Fig. 6: a V_d step at the mode's resonance, no controller.

    The target is the closed-form steady state G V (eq. 13 at s = 0), so the settling time is
    that of the envelope, 3 tau = 6 M/D for the 5 % band.
    """
    m = plate.modes[mode]
    t, k0 = _steps(4e-3 + 8 * m.tau_s, settings.sample_period_s)
    cmd = np.zeros((t.size, 4))
    cmd[k0:, 2 * mode] = OPEN_LOOP_VOLTAGE_V
    res = simulate(plate, cmd, controller_plate=controller_plate, drive_frequency_hz=m.resonance_hz, settings=settings,
                   fidelity=fidelity, closed_loop=False)
    steady = m.steady_velocity(OPEN_LOOP_VOLTAGE_V, m.resonance_hz)
    target = np.zeros_like(cmd)
    target[k0:, 2 * mode], target[k0:, 2 * mode + 1] = steady.real, steady.imag
    name = ("bending", "longitudinal")[mode]
    met = step_metrics(t, res.u_m_s[0], target, res.v_v[0], t_step_s=t[k0], modes=(mode,))
    return Experiment(name=f"open_loop_{name}", title=f"Fig. 6: open loop, {name} at resonance",
                      result=res, target=target, t_step_s=t[k0],
                      drive_frequency_hz=m.resonance_hz, metrics=met,
                      fidelity=fidelity, settings=settings)


def closed_loop_resonance(plate: PlateParameters, mode: int, *, fidelity: Fidelity = "averaged",
                          settings: ControllerSettings = ControllerSettings(),
        controller_plate: PlateParameters | None = None) -> Experiment:
    """Fig. 8: a U_d set-point step with each mode alone at its own resonance."""
    m = plate.modes[mode]
    t, k0 = _steps(15e-3, settings.sample_period_s)
    cmd = np.zeros((t.size, 4))
    cmd[k0:, 2 * mode] = RESONANCE_STEP_M_S
    enable = np.zeros((t.size, 2), dtype=bool)
    enable[:, mode] = True
    res = simulate(plate, cmd, controller_plate=controller_plate, enable=enable, drive_frequency_hz=m.resonance_hz,
                   settings=settings, fidelity=fidelity)
    name = ("bending", "longitudinal")[mode]
    met = step_metrics(t, res.u_m_s[0], cmd, res.v_v[0], t_step_s=t[k0], modes=(mode,))
    return Experiment(name=f"closed_loop_resonance_{name}",
                      title=f"Fig. 8: closed loop, {name} at its resonance", result=res,
                      target=cmd, t_step_s=t[k0], drive_frequency_hz=m.resonance_hz, metrics=met,
                      fidelity=fidelity, settings=settings)


def off_resonance(plate: PlateParameters, *, decoupling: bool | None = None,
                  fidelity: Fidelity = "averaged",
                  settings: ControllerSettings = ControllerSettings(),
                  drive_frequency_hz: float = PAPER_DRIVE_FREQUENCY_HZ,
                  controller_plate: PlateParameters | None = None,
                  label: str | None = None) -> Experiment:
    """Fig. 9: both modes at 34.2 kHz, U_Ld = U_Bq = 0.3 m/s step. ``decoupling`` (if given)
    overrides the settings'; ``label`` names the run (default "coupled" or "decoupled")."""
    if decoupling is not None:
        settings = replace(settings, decoupling=decoupling)
    decoupling = settings.decoupling
    t, k0 = _steps(40e-3, settings.sample_period_s)
    cmd = np.zeros((t.size, 4))
    cmd[k0:, 1] = SETPOINT_M_S
    cmd[k0:, 2] = SETPOINT_M_S
    res = simulate(plate, cmd, controller_plate=controller_plate, drive_frequency_hz=drive_frequency_hz, settings=settings,
                   fidelity=fidelity)
    met = step_metrics(t, res.u_m_s[0], cmd, res.v_v[0], t_step_s=t[k0])
    label = label or ("decoupled" if decoupling else "coupled")
    return Experiment(name=f"off_resonance_{label}",
                      title=f"Fig. 9: both modes at {drive_frequency_hz / 1e3:.2f} kHz, "
                            f"{label.replace('_', ' ')}",
                      result=res, target=cmd, t_step_s=t[k0],
                      drive_frequency_hz=drive_frequency_hz, metrics=met,
                      fidelity=fidelity, settings=settings)


def reversal(plate: PlateParameters, *, finger_force_n: float, fidelity: Fidelity = "averaged",
             settings: ControllerSettings = ControllerSettings(decoupling=True,
                                                               load_compensation=True),
             finger: FingerLoad = FingerLoad(),
             drive_frequency_hz: float = PAPER_DRIVE_FREQUENCY_HZ,
             controller_plate: PlateParameters | None = None,
             controller: str | None = None) -> Experiment:
    """Fig. 11: from steady U_Ld = U_Bq = 0.3 m/s, U_Bq -> -0.3 m/s (the click).

    ``controller`` names the settings in the run's name (``reversal_<controller>_finger``);
    without it the name says only what is off (``reversal_finger_no_load_compensation``)."""
    t_rev = 40e-3
    # 40 ms after it: the paper's PI settles its cross-coupled U_Bd in 12.5-13.6 ms, and the
    # steady state (the last 10 %) must come after that
    t = np.arange(int(round((t_rev + 40e-3) / settings.sample_period_s))) * settings.sample_period_s
    k_rev = int(round(t_rev / settings.sample_period_s))
    cmd = np.zeros((t.size, 4))
    cmd[:, 1] = SETPOINT_M_S
    cmd[:, 2] = SETPOINT_M_S
    cmd[k_rev:, 1] = -SETPOINT_M_S
    force = np.full(t.size, finger_force_n)
    res = simulate(plate, cmd, controller_plate=controller_plate, force_n=force, finger=finger, settings=settings,
                   drive_frequency_hz=drive_frequency_hz, fidelity=fidelity)
    met = step_metrics(t, res.u_m_s[0], cmd, res.v_v[0], t_step_s=t[k_rev])
    label = "finger" if finger_force_n > 0 else "no_finger"
    if controller is not None:
        label = f"{controller}_{label}"
    elif finger_force_n > 0 and not settings.load_compensation:
        label += "_no_load_compensation"
    return Experiment(name=f"reversal_{label}",
                      title=f"Fig. 11: ellipse reversal, {label.replace('_', ' ')} "
                            f"({finger_force_n:g} N)",
                      result=res, target=cmd, t_step_s=t[k_rev],
                      drive_frequency_hz=drive_frequency_hz, metrics=met,
                      fidelity=fidelity, settings=settings)


def fidelity_error(a: Experiment, b: Experiment, *, skip_s: float = FIDELITY_SKIP_S) -> dict:
    """Averaged vs carrier: worst |u_a - u_b| after t_step + skip, in fractions of the
    set-point magnitude, and the steady-state difference (last 10 %)."""
    t = a.result.t_s
    scale = float(np.abs(a.target).max())
    after = t >= a.t_step_s + skip_s
    diff = np.abs(a.result.u_m_s[0] - b.result.u_m_s[0])
    tail = slice(int(0.9 * t.size), None)
    steady = np.abs(a.result.u_m_s[0][tail].mean(0) - b.result.u_m_s[0][tail].mean(0))
    return {"max_relative_error": float(diff[after].max() / scale),
            "steady_state_relative_error": float(steady.max() / scale)}


#: the controllers :func:`run_all` compares, in order: the paper's first (what its figures
#: show), then psychoclick's (``psychoclick.device.trial_spec.CONTROLLERS``, which the CLI
#: passes: physics does not import the device layer)
PAPER, PSYCHOCLICK = "paper", "psychoclick"


def run_all(plate: PlateParameters, *, controllers: Mapping[str, ControllerSettings],
            fidelity: Fidelity = "averaged",
            controller_plate: PlateParameters | None = None) -> tuple[dict, list[Experiment]]:
    """Every experiment; returns (metrics dict, experiments).

    Figs. 9 and 11 run once per entry of ``controllers`` (name -> settings; the paper's PI as
    ``"paper"`` and psychoclick's as ``"psychoclick"``), Fig. 11 without a finger and with a
    0.7 N one; a last reversal with the finger under decoupling alone shows what the load
    compensation adds. ``controller_plate`` is the plate the controller is tuned on (e.g. an
    identified file); the experiments always drive ``plate``. The fidelity check compares the
    averaged and the carrier simulation of the paper's Fig. 9 run whatever ``fidelity`` the
    others use.
    """
    require(list(controllers)[:1] == [PAPER] and len(controllers) >= 2,
            f"'controllers' must name the paper's PI first and another after it "
            f"(got {list(controllers)})")
    kw = {"fidelity": fidelity, "controller_plate": controller_plate}
    exps = [
        open_loop(plate, 0, **kw), open_loop(plate, 1, **kw),
        closed_loop_resonance(plate, 0, **kw), closed_loop_resonance(plate, 1, **kw),
    ]
    for name, settings in controllers.items():
        exps.append(off_resonance(plate, settings=settings, label=name, **kw))
    for name, settings in controllers.items():
        for force in (0.0, FINGER_FORCE_N):
            exps.append(reversal(plate, finger_force_n=force, settings=settings,
                                 controller=name, **kw))
    exps.append(reversal(plate, finger_force_n=FINGER_FORCE_N,
                         settings=ControllerSettings(decoupling=True),
                         controller="decoupling_only", **kw))
    other = "carrier" if fidelity == "averaged" else "averaged"
    fig9_other = off_resonance(plate, settings=controllers[PAPER], fidelity=other,
                               controller_plate=controller_plate, label=PAPER)
    by = {e.name: e.metrics.to_dict() for e in exps}
    metrics = {
        "controllers": {name: _settings_dict(s) for name, s in controllers.items()},
        "open_loop": {"bending": by["open_loop_bending"],
                      "longitudinal": by["open_loop_longitudinal"]},
        "closed_loop_resonance": {"bending": by["closed_loop_resonance_bending"],
                                  "longitudinal": by["closed_loop_resonance_longitudinal"]},
        "off_resonance": {name: by[f"off_resonance_{name}"] for name in controllers},
        "reversal": {
            **{name: {"no_finger": by[f"reversal_{name}_no_finger"],
                      "finger": by[f"reversal_{name}_finger"]} for name in controllers},
            # decoupling without the force-scheduled load compensation (ours)
            "decoupling_only": {"finger": by["reversal_decoupling_only_finger"]},
        },
        "fidelity": fidelity_error(next(e for e in exps if e.name == f"off_resonance_{PAPER}"),
                                   fig9_other),
    }
    return metrics, exps


def _settings_dict(settings: ControllerSettings) -> dict:
    return {"response_time_s": settings.response_time_s, "decoupling": settings.decoupling,
            "load_compensation": settings.load_compensation}
