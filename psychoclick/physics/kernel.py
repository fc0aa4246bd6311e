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

Storing the traces is a large batch's main cost beyond the loop (issue 15): 300 trials x
1.5 s of float64 velocity and voltage traces are 288 MB of fresh pages to fault in and write
(1.2-2.4x the loop alone on the 2-core development machine, depending on its load). So they
are stored at the caller's precision (float32 is what a session file keeps; the loop itself
always runs in float64, so only the stored values are rounded) and only the traces the
caller reads are stored at all (``keep_u``, ``keep_v``). Most switches (closed loop,
decoupling, load compensation, fidelity, which traces to store; serial or parallel) are
compile-time constants: :func:`_batch_kernel` builds one kernel per setting that a process
uses, numba caches it on disk, and ``psychoclick warmup`` (run by ``tasks.py`` at install)
compiles the settings the shipped protocols use. The computation delay and the anti-windup
are tested at run time: they cost nothing measurable there (10.0-10.2 vs 10.2-10.5 ns per
mode-step, serial, best of 80 runs of 10 trials on the 2-core development machine), and
each would double the variants. Decoupling and load compensation at run time cost 3-7 %
and the stores -3 to +7 % in the same runs (1.4x in issue 15 with every switch at run
time), so they stay constants. (Running both
modes of a trial block by block, so that the second mode finds the block's arrays in cache,
was tried and measured no faster: the second pass hits the 36 MB L3. So were two
independent loops interleaved in one pass, for instruction-level parallelism, and the
force-dependent coefficients computed 64 steps at a time in a vectorised loop: a period is
bound by the throughput of its square root and divisions, not by the state recursion.)
Those coefficients are half the loop's cost: with the force changing every step a mode-step
costs 18.0 ns, with a constant force 8.7 ns (serial, the closed-loop benchmark's trials, on
the 2-core development machine). Two more ways around them were measured and dropped: computed
four steps ahead into a ring, off the state's critical path (no faster in the batch), and in
256-step blocks of branch-free vector loops (the square root and division vectorise, yet the
mode-step took 30 ns).
"""

from __future__ import annotations

import cmath
import functools
import math
import os

# numba's OpenMP threads spin-wait after every parallel region by default (GNU OpenMP:
# ~0.3 M spins). On a 2-core machine shared with other work, that spinning steals the core
# from the next serial stage: single trials run after a parallel batch took 10-20 ms instead
# of 0.8 ms (median of 50, measured on the 2-core development machine under load). Passive
# waiting sleeps instead; it is read when libgomp loads (numba's first parallel launch), and
# a value the user set wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba as nb
import numpy as np
from numba.extending import register_jitable

TWO_PI = 2.0 * math.pi


@register_jitable
def _exp_small(x):
    """e^{-x}: a degree-7 Taylor polynomial where |x| < 0.03 (exact to double precision)."""
    if -0.03 < x < 0.03:
        return 1.0 - x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (
            1.0 - x / 5.0 * (1.0 - x / 6.0 * (1.0 - x / 7.0))))))
    return math.exp(-x)


@register_jitable
def _rot_small(a):
    """e^{j a} for a tiny angle (|a| < 1e-3 here): series to a^5, exact to double precision."""
    if -1e-3 < a < 1e-3:
        a2 = a * a
        return complex(1.0 - a2 / 2.0 * (1.0 - a2 / 12.0), a * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0)))
    return complex(math.cos(a), math.sin(a))


def _run_mode(
    cmd_d, cmd_q, enable, force, w_drive,
    w0, mass, damping, ffac,
    finger_b1, finger_exp,
    kp, kit, decouple_coef, inv_ffac_nom, comp_b1, comp_exp,
    closed_loop, decouple, load_comp, delay, anti_windup, carrier,
    vmax, period,
    u_d_out, u_q_out, v_d_out, v_q_out, store_u, store_v, u_end,
):  # pragma: no cover - compiled; the .py_func twin is tested
    """One mode of one trial. Arrays are 1-D over the steps; outputs are written in place,
    u only if store_u, v only if store_v (an output not stored may be any array); u_end (2,)
    receives U[n], the phasor after the last period.

    w0, mass, damping, ffac: the true plate's mode (rad/s, kg, N s/m, N/V).
    kp, kit, decouple_coef, inv_ffac_nom: the controller's gains, 2 M dw / N and 1/N from
    the plate it was tuned on (it never sees the true plate); comp_b1, comp_exp: the
    finger-load model the controller believes in, for the load compensation. cmd is the set-point (closed loop) or the
    voltage (open loop), enable the drive's on/off, force the normal force in N.
    """
    # these switches are compile-time constants: each setting gets its own machine code with
    # the dead branches gone (issue 15: with every switch tested at run time in the loop, the
    # batch ran 1.4x slower and twice as slow serially, 31.8 vs 14.7 ns per mode and step).
    # delay and anti_windup are run-time flags: a branch each that costs nothing measurable
    # (module docstring), and half as many variants to compile for each
    nb.literally(closed_loop)
    nb.literally(decouple)
    nb.literally(load_comp)
    nb.literally(carrier)
    nb.literally(store_u)
    nb.literally(store_v)
    n = len(cmd_d)
    dw = w_drive - w0
    stiff = mass * w0 * w0
    vmax2 = vmax * vmax
    bgain = ffac / (2.0 * mass)
    # the cross-coupling rotation of one period, e^{-j dw T}: constant, the decay is not
    rot_r = math.cos(dw * period)
    rot_i = -math.sin(dw * period)
    decay0 = math.exp(-damping / (2.0 * mass) * period)
    # the unloaded carrier oscillator: s0 = -alpha0 + j wd0 over T and over -T_c/4
    alpha0 = damping / (2.0 * mass)
    wd0 = math.sqrt(w0 * w0 - alpha0 * alpha0)
    z0_period = cmath.exp(complex(-alpha0, wd0) * period)
    step_back0 = cmath.exp(-complex(-alpha0, wd0) * (0.25 * TWO_PI / w_drive))
    rot_carrier = cmath.exp(1j * w_drive * period)
    rot0 = 1.0 + 0j
    k_phase = 0
    c_alpha = alpha0
    inv_wd = 1.0 / wd0
    z_period = z0_period
    step_back = step_back0
    c_wp = 0j
    # controller state (real and imaginary parts kept apart: no complex abs on the hot path)
    i_d = 0.0
    i_q = 0.0
    vp_d = 0.0
    vp_q = 0.0
    # plate state: averaged phasor, or carrier displacement/velocity and carrier phase
    ua_d = 0.0
    ua_q = 0.0
    w_pos = 0.0
    w_vel = 0.0
    um_d = 0.0
    um_q = 0.0
    quarter = 0.25 * TWO_PI / w_drive
    # quantities that depend on the force only, recomputed when it changes
    f_last = -1.0
    b = 0.0
    bhat = 0.0
    e_r = 0.0
    e_i = 0.0
    g_r = 0.0
    g_i = 0.0
    for k in range(n):
        if (not enable[k] and vp_d == 0.0 and vp_q == 0.0 and um_d == 0.0 and um_q == 0.0
                and ua_d == 0.0 and ua_q == 0.0 and w_pos == 0.0 and w_vel == 0.0):
            # drive off and plate exactly at rest: the period changes nothing (0 stays 0
            # whatever the finger's load), so skip its arithmetic; the carrier still turns
            i_d = 0.0
            i_q = 0.0
            if store_u:
                u_d_out[k] = 0.0
                u_q_out[k] = 0.0
            if store_v:
                v_d_out[k] = 0.0
                v_q_out[k] = 0.0
            if carrier:
                k_phase += 1
                if k_phase & 1023 == 0:
                    rot0 = cmath.exp(1j * ((w_drive * period * k_phase) % TWO_PI))
                else:
                    rot0 = rot0 * rot_carrier
            continue
        f = force[k]
        if f != f_last:
            f_last = f
            # b = b1 F^a; the square root (the default exponent) is far cheaper than pow
            if f <= 0.0:
                load = 0.0
            elif finger_exp == 0.5:
                load = math.sqrt(f)
            else:
                load = math.exp(finger_exp * math.log(f))
            b = finger_b1 * load
            if comp_exp == finger_exp:
                bhat = comp_b1 * load
            elif f > 0.0:
                bhat = comp_b1 * math.exp(comp_exp * math.log(f))
            else:
                bhat = 0.0
            alpha = (damping + b) / (2.0 * mass)
            if carrier:
                # the free oscillator of this period: s = -alpha + j wd, its exponentials
                # over T and over a quarter carrier period, and 1/den of the steady state.
                # Written as corrections of the unloaded values: e^{-x} by its series (the
                # finger's x = b T / 2M < 0.03) and wd T by a tiny angle, exact to double
                # precision, so a changing force costs no transcendental function.
                c_alpha = alpha
                wd = math.sqrt(w0 * w0 - alpha * alpha)
                inv_wd = 1.0 / wd
                dphi_t = (wd - wd0) * period
                dphi_q = -(wd - wd0) * quarter
                x = b * period / (2.0 * mass)
                xq = -b * quarter / (2.0 * mass)
                z_period = z0_period * _exp_small(x) * _rot_small(dphi_t)
                step_back = step_back0 * _exp_small(xq) * _rot_small(dphi_q)
                c_wp = ffac / complex(stiff - mass * w_drive * w_drive, w_drive * (damping + b))
            else:
                # e = e^{lT}, g = (e - 1)/l * N/(2M), l = -alpha - j dw  (exact ZOH, eq. 8)
                # e^{-alpha T} = e^{-alpha0 T} e^{-x}, x = b T/(2M) < 0.03 for any finger:
                # a degree-7 Taylor polynomial is exact to double precision there
                decay = decay0 * _exp_small(b * period / (2.0 * mass))
                e_r = decay * rot_r
                e_i = decay * rot_i
                inv_den = 1.0 / (alpha * alpha + dw * dw)
                # 1/l = (-alpha + j dw)/(alpha^2 + dw^2)
                il_r = -alpha * inv_den
                il_i = dw * inv_den
                g_r = ((e_r - 1.0) * il_r - e_i * il_i) * bgain
                g_i = ((e_r - 1.0) * il_i + e_i * il_r) * bgain
        # --- controller (reads U[k], sets V[k]) ---
        if not enable[k]:
            v_d = 0.0
            v_q = 0.0
            i_d = 0.0
            i_q = 0.0
        elif not closed_loop:
            v_d = cmd_d[k]
            v_q = cmd_q[k]
            mag2 = v_d * v_d + v_q * v_q
            if mag2 > vmax2:
                sc = vmax / math.sqrt(mag2)
                v_d *= sc
                v_q *= sc
        else:
            e_d = cmd_d[k] - um_d
            e_q = cmd_q[k] - um_q
            ff_d = 0.0
            ff_q = 0.0
            if decouple:
                # j c U = (-c U_q, c U_d)
                ff_d -= decouple_coef * um_q
                ff_q += decouple_coef * um_d
            if load_comp:
                # the finger's damping b(F) U, from the force sensor (controller docstring)
                cb = bhat * inv_ffac_nom
                ff_d += cb * um_d
                ff_q += cb * um_q
            # the documented PI, C(z) = K_P + K_I T/(z - 1): V[k] = K_P e[k] + I[k], then
            # I[k+1] = I[k] + K_I T e[k]. The output uses the integrator *before* this
            # period's error; that puts the PI zero at 1 - K_I T/K_P = a, on the plant pole
            # (controller docstring), so the loop is first order and settles in exactly t_r.
            v_d = kp * e_d + i_d + ff_d
            v_q = kp * e_q + i_q + ff_q
            n_d = i_d + kit * e_d
            n_q = i_q + kit * e_q
            mag2 = v_d * v_d + v_q * v_q
            if mag2 > vmax2:
                sc = vmax / math.sqrt(mag2)
                v_d *= sc
                v_q *= sc
                if anti_windup:
                    # conditional integration: freeze the integrator while saturated and
                    # keep it within the output limit (no wind-up to unwind on recovery)
                    n_d = i_d
                    n_q = i_q
                    im2 = n_d * n_d + n_q * n_q
                    if im2 > vmax2:
                        sc = vmax / math.sqrt(im2)
                        n_d *= sc
                        n_q *= sc
            i_d = n_d
            i_q = n_q
        if delay:
            va_d = vp_d
            va_q = vp_q
            vp_d = v_d
            vp_q = v_q
        else:
            va_d = v_d
            va_q = v_q
        if store_u:
            u_d_out[k] = um_d
            u_q_out[k] = um_q
        if store_v:
            v_d_out[k] = va_d
            v_q_out[k] = va_q

        # --- plate over [kT, (k+1)T] ---
        if not carrier:
            nd = e_r * ua_d - e_i * ua_q + g_r * va_d - g_i * va_q
            ua_q = e_r * ua_q + e_i * ua_d + g_r * va_q + g_i * va_d
            ua_d = nd
            um_d = ua_d
            um_q = ua_q
        else:
            # particular (steady) solution for this period's drive: W = N V / den
            wp = complex(va_d, va_q) * c_wp
            pp = 1j * w_drive * wp  # velocity phasor, demodulates exactly to itself
            h_pos = w_pos - (wp * rot0).imag
            h_vel = w_vel - (pp * rot0).imag
            # free response: x_h(t) = Re/Im of e^{s t} combinations of (h_pos, h_vel)
            c_pos = (h_vel + c_alpha * h_pos) * inv_wd
            c_vel = (w0 * w0 * h_pos + c_alpha * h_vel) * inv_wd
            rot1 = rot0 * rot_carrier
            # the four lock-in samples at tau_m = T - m T_c/4, m = 0..3
            z = z_period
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
            um_d = pp.real + 0.5 * ((uh0 - uh2) * s1 + (uh3 - uh1) * c1)
            um_q = pp.imag + 0.5 * ((uh0 - uh2) * c1 + (uh1 - uh3) * s1)
            # the carrier phase advances by w T each period; re-anchor it on the exact
            # phase every 1024 periods so rounding cannot accumulate
            k_phase += 1
            if k_phase & 1023 == 0:
                rot0 = cmath.exp(1j * ((w_drive * period * k_phase) % TWO_PI))
            else:
                rot0 = rot1
    # the state the trial ends in, U[n], kept whatever is stored (and the loop's one
    # observable effect when nothing is: the compiler may not drop it)
    u_end[0] = um_d
    u_end[1] = um_q


# fastmath limited to fused multiply-add and x/y as x*(1/y) (within an ulp of the exact
# division): 30 % faster and no approximate functions. Results are identical run to run on a
# machine; across CPUs with and without FMA the last bits of a trace may differ.
_run_mode_jit = nb.njit(cache=True, nogil=True, error_model="numpy",
                        fastmath={"arcp", "contract"})(_run_mode)


# error_model="numpy": no zero-division checks on the hot path (no divisor here is ever 0:
# masses, damping and alpha^2 + dw^2 > 0), identical results otherwise
@functools.cache
def _batch_kernel(closed_loop, decouple, load_comp, carrier, store_u, store_v, parallel):
    """All trials x both modes for one setting of the compile-time switches, compiled with
    them as constants (and trials on numba's threads if ``parallel``); ``delay`` and
    ``anti_windup`` are the kernel's run-time arguments. Shapes: cmd (n, T, 4) with
    components [bd, bq, ld, lq]; u_out/v_out (n, T, 4) when stored (any (n, ., 4) array
    otherwise); u_end (n, 4); enable (n, T, 2); force (n, T); w_drive (n,); plate_true
    (2, 4) [w0, mass, damping, ffac]; finger (3,) [b1_B, b1_L, exponent]; gains (n, 2, 4)
    [kp, kit, decouple_coef, 1/N] per trial and mode; finger_ctrl (3,) the controller's
    finger model for the load compensation."""
    # a free variable, so that numba's on-disk cache keys the serial and parallel builds
    # apart: it keys a function by its code and closure, not by the njit options, and one
    # function jitted twice with and without parallel=True loaded whichever build was cached
    # first for both (so the "parallel" batch could run on one thread)
    trials = nb.prange if parallel else range

    def run(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, delay,
            anti_windup, vmax, period, u_out, v_out, u_end):  # pragma: no cover - compiled
        for i in trials(cmd.shape[0]):
            for m in range(2):
                _run_mode_jit(
                    cmd[i, :, 2 * m], cmd[i, :, 2 * m + 1], enable[i, :, m], force[i], w_drive[i],
                    plate_true[m, 0], plate_true[m, 1], plate_true[m, 2], plate_true[m, 3],
                    finger[m], finger[2],
                    gains[i, m, 0], gains[i, m, 1], gains[i, m, 2], gains[i, m, 3],
                    finger_ctrl[m], finger_ctrl[2],
                    closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period,
                    u_out[i, :, 2 * m], u_out[i, :, 2 * m + 1],
                    v_out[i, :, 2 * m], v_out[i, :, 2 * m + 1], store_u, store_v,
                    u_end[i, 2 * m:2 * m + 2],
                )

    return nb.njit(cache=True, parallel=parallel, nogil=True, error_model="numpy")(run)


def _outputs(shape, dtype, keep_u, keep_v):
    n = shape[0]
    return tuple(np.empty(shape if keep else (n, 0, 4), dtype=dtype) for keep in (keep_u, keep_v))


def run_batch(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, *,
              closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period,
              parallel=True, dtype=np.float64, keep_u=True, keep_v=True):
    """Allocate outputs and run the compiled batch kernel; returns (u, v), each (n, T, 4)
    of ``dtype`` (float64 or float32: the loop itself always runs in float64, only the
    stored values are rounded), or None where not kept."""
    u, v = _outputs(cmd.shape, dtype, keep_u, keep_v)
    # the controller's switches do nothing in open loop: one kernel serves all their settings
    # (every setting costs a compilation, a few seconds, once per machine)
    closed_loop = bool(closed_loop)
    decouple, load_comp, anti_windup = (bool(x) and closed_loop
                                        for x in (decouple, load_comp, anti_windup))
    # one trial has nothing to share out: waking numba's threads for it costs more than the
    # trial (tens of ms when the machine is busy)
    kern = _batch_kernel(closed_loop, decouple, load_comp, bool(carrier), bool(keep_u),
                         bool(keep_v), bool(parallel and cmd.shape[0] > 1))
    u_end = np.empty((cmd.shape[0], 4))
    kern(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, bool(delay),
         anti_windup, float(vmax), float(period), u, v, u_end)
    return (u if keep_u else None), (v if keep_v else None)


def run_python(cmd, enable, force, w_drive, plate_true, finger, gains, finger_ctrl, *,
               closed_loop, decouple, load_comp, delay, anti_windup, carrier, vmax, period,
               parallel=True, dtype=np.float64, keep_u=True, keep_v=True):
    """The same computation in the plain Python interpreter (reference and baseline;
    ``parallel`` is accepted for the same signature and ignored)."""
    steps = cmd.shape[1]
    u, v = _outputs(cmd.shape, dtype, keep_u, keep_v)
    for i in range(cmd.shape[0]):
        for m in range(2):
            u_d, u_q, v_d, v_q = ([0.0] * steps for _ in range(4))
            u_end = [0.0, 0.0]
            _run_mode(
                cmd[i, :, 2 * m].tolist(), cmd[i, :, 2 * m + 1].tolist(),
                enable[i, :, m].tolist(), force[i].tolist(), float(w_drive[i]),
                *map(float, plate_true[m]), float(finger[m]), float(finger[2]),
                *map(float, gains[i, m]), float(finger_ctrl[m]), float(finger_ctrl[2]),
                closed_loop, decouple, load_comp, delay, anti_windup, carrier, float(vmax),
                float(period), u_d, u_q, v_d, v_q, keep_u, keep_v, u_end,
            )
            if keep_u:
                u[i, :, 2 * m], u[i, :, 2 * m + 1] = u_d, u_q
            if keep_v:
                v[i, :, 2 * m], v[i, :, 2 * m + 1] = v_d, v_q
    return (u if keep_u else None), (v if keep_v else None)
