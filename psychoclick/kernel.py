"""The closed-loop kernel: plate + four PI loops, one 100 us control period per step.

This is the hot path (300 trials x 15,000 steps x 2 modes per study), so it is written as
plain loops compiled with numba; ``_run_mode.py_func`` is the same code run by the Python
interpreter, which the tests use to check the compiled kernel and the benchmark as the
"plain Python loop" baseline.

Timing convention, as on the DSP: at step k the controller reads the measured phasor U[k],
computes V[k], and V[k] is held over [kT, (k+1)T] (zero-order hold); the plate then gives
U[k+1]. The outputs record U[k] and V[k].

Two fidelities of the same plate:

averaged (paper eq. 8), per mode, with U = U_d + j U_q and V = V_d + j V_q:
    2M U' = N V - (D + b) U - j 2M dw U
a complex scalar first-order system, integrated exactly over the hold period (ZOH through
the exponential): U[k+1] = e^{lT} U[k] + (e^{lT} - 1)/l * N/(2M) V[k],
l = -(D + b)/(2M) - j dw. b is the finger's added damping at that sample.

carrier (paper eqs. 1-2): M w'' + (D + b) w' + K w = N v(t) with the real drive
v(t) = V_d sin(wt) + V_q cos(wt) = Im(V e^{jwt}) (eq. 5), V held over each period. The exact
solution over one period is the block-triangular exponential of [[A, B V], [0, Omega]] with the
carrier (sin, cos) as extra states (Van Loan); its closed form is the particular solution
w_p(t) = Im(W e^{jwt}), W = N V / (K - M w^2 + j w (D + b)), plus the free response
Phi(t) (x_k - x_p(t_k)) of the damped oscillator, which is what we evaluate (it is cheaper,
handles the finger's time-varying b without a new matrix exponential per sample, and the
tests check it against scipy's expm of the augmented matrix).
The sensor is demodulated as the DSP does it: four samples of the velocity a quarter carrier
period apart, ending at t_{k+1} (quadrature sampling at 4 f), projected on sin and cos of the
carrier phase. Four uniform samples over one whole cycle reject the 2w term exactly, so a
steady sinusoid demodulates to its exact phasor; the free (beat) response is what remains,
and that is the difference to the averaged model the tests bound.
"""

from __future__ import annotations

import cmath
import math

import numba as nb
import numpy as np

TWO_PI = 2.0 * math.pi


def _run_mode(
    cmd_d, cmd_q, enable, force, w_drive,
    w0, mass, damping, ffac,
    finger_b1, finger_exp,
    kp, kit, decouple_coef, inv_ffac_nom, comp_b1, comp_exp,
    closed_loop, decouple, load_comp, delay, anti_windup, carrier,
    vmax, period,
    u_d_out, u_q_out, v_d_out, v_q_out,
):  # pragma: no cover - compiled; the .py_func twin is tested
    """One mode of one trial. Arrays are 1-D over the steps; outputs are written in place.

    w0, mass, damping, ffac: the true plate's mode (rad/s, kg, N s/m, N/V).
    kp, kit, decouple_coef, inv_ffac_nom: the controller's gains, 2 M dw / N and 1/N from
    the plate it was tuned on (it never sees the true plate); comp_b1, comp_exp: the
    finger-load model the controller believes in, for the load compensation. cmd is the set-point (closed loop) or the
    voltage (open loop), enable the drive's on/off, force the normal force in N.
    """
    n = len(cmd_d)
    dw = w_drive - w0
    stiff = mass * w0 * w0
    # controller state
    integ = 0j
    v_prev = 0j
    # plate state: averaged phasor, or carrier displacement/velocity and carrier phase
    u_avg = 0j
    w_pos = 0.0
    w_vel = 0.0
    theta = 0.0
    u_meas = 0j
    quarter = 0.25 * TWO_PI / w_drive
    for k in range(n):
        # --- controller (reads U[k], sets V[k]) ---
        ref = complex(cmd_d[k], cmd_q[k])
        if not enable[k]:
            v_new = 0j
            integ = 0j
        elif not closed_loop:
            v_new = ref
            mag = abs(v_new)
            if mag > vmax:
                v_new = v_new * (vmax / mag)
        else:
            err = ref - u_meas
            ff = 0j
            if decouple:
                ff += 1j * decouple_coef * u_meas
            if load_comp and force[k] > 0.0:
                # the finger's damping b(F) U, from the force sensor (controller docstring)
                ff += comp_b1 * force[k] ** comp_exp * inv_ffac_nom * u_meas
            integ_next = integ + kit * err
            v_new = kp * err + integ_next + ff
            mag = abs(v_new)
            if mag > vmax:
                v_new = v_new * (vmax / mag)
                if anti_windup:
                    # conditional integration: freeze the integrator while saturated and
                    # keep it within the output limit (no wind-up to unwind on recovery)
                    integ_next = integ
                    im = abs(integ_next)
                    if im > vmax:
                        integ_next = integ_next * (vmax / im)
            integ = integ_next
        if delay:
            v_apply = v_prev
            v_prev = v_new
        else:
            v_apply = v_new
        u_d_out[k] = u_meas.real
        u_q_out[k] = u_meas.imag
        v_d_out[k] = v_apply.real
        v_q_out[k] = v_apply.imag

        # --- plate over [kT, (k+1)T] ---
        f = force[k]
        b = finger_b1 * f**finger_exp if f > 0.0 else 0.0
        dtot = damping + b
        if not carrier:
            lam = complex(-dtot / (2.0 * mass), -dw)
            e = cmath.exp(lam * period)
            u_avg = e * u_avg + (e - 1.0) / lam * (ffac / (2.0 * mass)) * v_apply
            u_meas = u_avg
        else:
            # particular (steady) solution for this period's drive
            wp = ffac * v_apply / complex(stiff - mass * w_drive * w_drive, w_drive * dtot)
            pp = 1j * w_drive * wp  # velocity phasor, demodulates exactly to itself
            rot0 = cmath.exp(1j * theta)
            h_pos = w_pos - (wp * rot0).imag
            h_vel = w_vel - (pp * rot0).imag
            alpha = dtot / (2.0 * mass)
            wd = math.sqrt(w0 * w0 - alpha * alpha)
            s = complex(-alpha, wd)
            # free response: x_h(t) = Re/Im of e^{s t} combinations of (h_pos, h_vel)
            c_pos = (h_vel + alpha * h_pos) / wd
            c_vel = (w0 * w0 * h_pos + alpha * h_vel) / wd
            theta = (theta + w_drive * period) % TWO_PI
            rot1 = cmath.exp(1j * theta)
            # the four lock-in samples at tau_m = T - m T_c/4, m = 0..3
            z = cmath.exp(s * period)
            step_back = cmath.exp(-s * quarter)
            uh0 = h_vel * z.real - c_vel * z.imag
            w_pos = h_pos * z.real + c_pos * z.imag + (wp * rot1).imag
            w_vel = uh0 + (pp * rot1).imag
            z = z * step_back
            uh1 = h_vel * z.real - c_vel * z.imag
            z = z * step_back
            uh2 = h_vel * z.real - c_vel * z.imag
            z = z * step_back
            uh3 = h_vel * z.real - c_vel * z.imag
            s1 = rot1.imag
            c1 = rot1.real
            hd = 0.5 * ((uh0 - uh2) * s1 + (uh3 - uh1) * c1)
            hq = 0.5 * ((uh0 - uh2) * c1 + (uh1 - uh3) * s1)
            u_meas = pp + complex(hd, hq)


_run_mode_jit = nb.njit(cache=True, nogil=True)(_run_mode)


@nb.njit(cache=True, parallel=True, nogil=True)
def _run_batch(
    cmd, enable, force, w_drive,
    plate_true, finger, gains, finger_ctrl,
    closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period,
    u_out, v_out,
):  # pragma: no cover - compiled
    """All trials x both modes; trials in parallel. Shapes: cmd/u_out/v_out (n, T, 4) with
    components [bd, bq, ld, lq]; enable (n, T, 2); force (n, T); w_drive (n,);
    plate_true (2, 4) [w0, mass, damping, ffac]; finger (3,) [b1_B, b1_L, exponent];
    gains (n, 2, 4) [kp, kit, decouple_coef, 1/N] per trial and mode; finger_ctrl (3,) the
    controller's finger model for the load compensation."""
    n = cmd.shape[0]
    for i in nb.prange(n):
        for m in range(2):
            _run_mode_jit(
                cmd[i, :, 2 * m], cmd[i, :, 2 * m + 1], enable[i, :, m], force[i], w_drive[i],
                plate_true[m, 0], plate_true[m, 1], plate_true[m, 2], plate_true[m, 3],
                finger[m], finger[2],
                gains[i, m, 0], gains[i, m, 1], gains[i, m, 2], gains[i, m, 3],
                finger_ctrl[m], finger_ctrl[2],
                closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period,
                u_out[i, :, 2 * m], u_out[i, :, 2 * m + 1],
                v_out[i, :, 2 * m], v_out[i, :, 2 * m + 1],
            )


def run_batch(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, *,
              closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period):
    """Allocate outputs and run the compiled batch kernel; returns (u, v), each (n, T, 4)."""
    u = np.empty(cmd.shape, dtype=np.float64)
    v = np.empty(cmd.shape, dtype=np.float64)
    _run_batch(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, closed_loop,
               decouple, load_comp, delay, anti_windup, carrier, float(vmax), float(period), u, v)
    return u, v


def run_python(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, *,
               closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period):
    """The same computation in the plain Python interpreter (reference and baseline)."""
    u = np.empty(cmd.shape, dtype=np.float64)
    v = np.empty(cmd.shape, dtype=np.float64)
    for i in range(cmd.shape[0]):
        for m in range(2):
            _run_mode(
                cmd[i, :, 2 * m].tolist(), cmd[i, :, 2 * m + 1].tolist(),
                enable[i, :, m].tolist(), force[i].tolist(), float(w_drive[i]),
                *map(float, plate_true[m]), float(finger[m]), float(finger[2]),
                *map(float, gains[i, m]), float(finger_ctrl[m]), float(finger_ctrl[2]),
                closed_loop, decouple, load_comp, delay, anti_windup, carrier, float(vmax),
                float(period),
                u_d := [0.0] * cmd.shape[1], u_q := [0.0] * cmd.shape[1],
                v_d := [0.0] * cmd.shape[1], v_q := [0.0] * cmd.shape[1],
            )
            u[i, :, 2 * m], u[i, :, 2 * m + 1] = u_d, u_q
            v[i, :, 2 * m], v[i, :, 2 * m + 1] = v_d, v_q
    return u, v
