"""Simulating the plate under its controller: the public face of :mod:`psychoclick.physics.kernel`.

:func:`simulate` takes set-point (or voltage) traces for a batch of trials and returns a
frozen :class:`LoopResult`. The controller is tuned on ``controller_plate`` (what the
experimenter identified, the nominal plate by default) and drives ``plate`` (the truth).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from psychoclick.errors import require
from psychoclick.physics import kernel
from psychoclick.physics.controller import ControllerSettings, tune
from psychoclick.physics.finger import NO_FINGER, FingerLoad
from psychoclick.physics.plate import PAPER_DRIVE_FREQUENCY_HZ, PlateParameters

Fidelity = Literal["averaged", "carrier"]
FIDELITIES: tuple[str, ...] = ("averaged", "carrier")
#: Component order of every (..., 4) array: bending d, bending q, longitudinal d, longitudinal q.


@dataclass(frozen=True, kw_only=True)
class LoopResult:
    """Traces of a batch of trials, sampled at the control period.

    u_m_s: measured (d,q) velocities (n, T, 4); v_v: applied voltages (n, T, 4), or None
    when :func:`simulate` was told not to keep them; both of the dtype it was given.
    command: the set-points in m/s (closed loop) or voltages in V (open loop).
    """

    sample_period_s: float
    command: np.ndarray
    enable: np.ndarray
    force_n: np.ndarray
    u_m_s: np.ndarray
    v_v: np.ndarray | None
    closed_loop: bool

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.u_m_s.shape[1]) * self.sample_period_s


def _batch(a: np.ndarray, ndim: int, dtype) -> np.ndarray:
    a = np.asarray(a, dtype=dtype)
    return np.ascontiguousarray(a[None] if a.ndim == ndim - 1 else a)


def _full(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``shape``, copied only when it is not already that array."""
    return a if a.shape == shape and a.flags.c_contiguous else np.broadcast_to(a, shape).copy()


def kernel_arguments(
    plate: PlateParameters,
    command: np.ndarray,
    *,
    enable: np.ndarray | None = None,
    force_n: np.ndarray | None = None,
    drive_frequency_hz: float | np.ndarray = PAPER_DRIVE_FREQUENCY_HZ,
    settings: ControllerSettings = ControllerSettings(),
    controller_plate: PlateParameters | None = None,
    finger: FingerLoad = NO_FINGER,
    controller_finger: FingerLoad | None = None,
    fidelity: Fidelity = "averaged",
    closed_loop: bool = True,
) -> tuple[tuple, dict]:
    """(args, kwargs) of :func:`psychoclick.physics.kernel.run_batch` (or its interpreter
    twin ``run_python``) for :func:`simulate`'s inputs: the batch arrays, the gains tuned on
    the nominal plate, and the switches. ``args[:3]`` are the command, enable and force
    arrays of shape (n, T, 4), (n, T, 2) and (n, T)."""
    require(fidelity in FIDELITIES, f"'fidelity' must be one of {FIDELITIES} (got {fidelity!r})")
    cmd = _batch(command, 3, np.float64)
    require(cmd.ndim == 3 and cmd.shape[2] == 4,
            f"'command' must have shape (T, 4) or (n, T, 4) (got {np.shape(command)})")
    n, steps, _ = cmd.shape
    en = (np.ones((n, steps, 2), dtype=np.bool_) if enable is None
          else _full(_batch(enable, 3, np.bool_), (n, steps, 2)))
    force = (np.zeros((n, steps)) if force_n is None
             else _full(_batch(force_n, 2, np.float64), (n, steps)))
    w_drive = 2 * np.pi * np.broadcast_to(np.asarray(drive_frequency_hz, dtype=float), (n,)).copy()
    nominal = controller_plate or plate
    gains_b, gains_l = tune(nominal, settings)
    gains = np.empty((n, 2, 4))
    for m, (mode, g) in enumerate(zip(nominal.modes, (gains_b, gains_l), strict=True)):
        gains[:, m, 0] = g.kp_v_s_per_m
        gains[:, m, 1] = g.ki_t_v_s_per_m
        # 2 M dw / N = tau dw / G: the decoupling feed-forward (controller module docstring)
        gains[:, m, 2] = mode.tau_s * (w_drive - mode.omega0_rad_s) / mode.gain_m_s_per_v
        gains[:, m, 3] = 1.0 / mode.force_factor_n_per_v
    plate_true = np.array([[m.omega0_rad_s, m.modal_mass_kg, m.damping_n_s_m,
                            m.force_factor_n_per_v] for m in plate.modes])
    finger_arr = np.array([finger.bending_damping_n_s_m_at_1n,
                           finger.longitudinal_damping_n_s_m_at_1n, finger.force_exponent])
    believed = controller_finger or finger
    finger_ctrl = np.array([believed.bending_damping_n_s_m_at_1n,
                            believed.longitudinal_damping_n_s_m_at_1n, believed.force_exponent])
    args = (cmd, en, force, w_drive, plate_true, finger_arr, gains, finger_ctrl)
    kwargs = dict(closed_loop=closed_loop, decouple=settings.decoupling,
                  load_comp=settings.load_compensation, delay=settings.computation_delay,
                  anti_windup=settings.anti_windup, carrier=(fidelity == "carrier"),
                  vmax=settings.voltage_limit_v, period=settings.sample_period_s)
    return args, kwargs


def simulate(
    plate: PlateParameters,
    command: np.ndarray,
    *,
    enable: np.ndarray | None = None,
    force_n: np.ndarray | None = None,
    drive_frequency_hz: float | np.ndarray = PAPER_DRIVE_FREQUENCY_HZ,
    settings: ControllerSettings = ControllerSettings(),
    controller_plate: PlateParameters | None = None,
    finger: FingerLoad = NO_FINGER,
    controller_finger: FingerLoad | None = None,
    fidelity: Fidelity = "averaged",
    closed_loop: bool = True,
    parallel: bool = True,
    trace_dtype: type = np.float64,
    voltages: bool = True,
) -> LoopResult:
    """Run the plate under the (d,q) PI controller (or open loop) for a batch of trials.

    command: (T, 4) or (n, T, 4) set-points [U_Bd, U_Bq, U_Ld, U_Lq] in m/s (closed loop) or
    voltages in V (open loop). enable: (.., T, 2) drive on/off per mode (default: always
    on). force_n: (.., T) normal force (finger load).
    drive_frequency_hz: scalar or (n,). parallel: the trials on numba's threads (False: one
    thread, for a caller that runs several batches at once). trace_dtype: float64 (default)
    or float32, the precision the traces are stored at (a session file keeps float32; the
    loop runs in float64 either way, so float32 traces are the float64 ones rounded).
    voltages: False keeps no voltage traces (``v_v`` is None), for a caller that reads only
    the velocities (the tactile features); the velocities are the same.
    """
    dtype = np.dtype(trace_dtype)
    require(dtype in (np.dtype(np.float64), np.dtype(np.float32)),
            f"'trace_dtype' must be float64 or float32 (got trace_dtype={dtype})")
    args, kwargs = kernel_arguments(
        plate, command, enable=enable, force_n=force_n, drive_frequency_hz=drive_frequency_hz,
        settings=settings, controller_plate=controller_plate, finger=finger,
        controller_finger=controller_finger, fidelity=fidelity, closed_loop=closed_loop)
    u, v = kernel.run_batch(*args, **kwargs, parallel=parallel, dtype=dtype, keep_v=voltages)
    cmd, en, force = args[:3]
    return LoopResult(sample_period_s=settings.sample_period_s, command=cmd, enable=en,
                      force_n=force, u_m_s=u, v_v=v, closed_loop=closed_loop)
