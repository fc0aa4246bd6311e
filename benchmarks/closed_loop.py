"""Benchmark: the closed loop for one study's worth of trials (issues 2 and 15).

    python benchmarks/closed_loop.py [--json FILE] [--quick]

300 trials x 1.5 s at 10 kHz, both modes, four PI loops, saturation, decoupling and the
finger load on. The batch is timed with every trace kept as float64 (what simulate() returns
by default), with float32 traces (the precision a session file stores), with the velocities
only (what the tactile features read), and with no trace stored at all (the loop's own cost,
the floor of the others: the kernel still writes each trial's final state, so the compiler
cannot drop the loop); each against one trial and against that no-trace loop, as ratios.
The variants run round-robin (best of 7 each), so a load on the machine hits them alike.
Then the carrier fidelity's batch, the start-up time (a fresh interpreter importing
psychoclick and running one tiny simulation: imports plus loading the compiled kernel from
numba's cache), and the same single trial with python-control 0.10's
``input_output_response`` and with the plain Python loop (the kernel's interpreter twin),
as ratios against our single-trial time, all from this one process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

from psychoclick.physics import kernel
from psychoclick.physics.controller import ControllerSettings, tune
from psychoclick.physics.finger import FingerLoad
from psychoclick.physics.loop import kernel_arguments, simulate
from psychoclick.physics.plate import PlateParameters

PLATE = PlateParameters()
SETTINGS = ControllerSettings(decoupling=True, load_compensation=True)
N_TRIALS, DURATION_S, T = 300, 1.5, 100e-6
STEPS = int(DURATION_S / T)
TARGETS = {"batch_300_s": 0.07, "single_trial_s": 2e-3, "startup_s": 1.5}


def scenario(n: int):
    """Click-like profiles: on at 0.2 s, reversal at 0.5 s, off at 1.2 s; force ramp 0-1 N."""
    t = np.arange(STEPS) * T
    cmd = np.zeros((n, STEPS, 4))
    on = (t >= 0.2) & (t < 1.2)
    cmd[:, on, 1] = 0.3
    cmd[:, on, 2] = 0.3
    cmd[:, (t >= 0.5) & (t < 1.2), 1] = -0.3
    enable = np.repeat(on[None, :, None], 2, axis=2).repeat(n, axis=0)
    force = np.clip(np.interp(t, [0, 0.6, 1.2, 1.5], [0, 1.0, 0.0, 0.0]), 0, None)
    force = np.repeat(force[None], n, axis=0)
    return cmd, enable, force


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def run_ours(n, fidelity="averaged", **kw):
    cmd, enable, force = scenario(n)
    return lambda: simulate(PLATE, cmd, enable=enable, force_n=force, settings=SETTINGS,
                            finger=FingerLoad(), fidelity=fidelity, **kw)


def kernel_args(n):
    """simulate()'s arguments to the kernel for the scenario."""
    cmd, enable, force = scenario(n)
    return kernel_arguments(PLATE, cmd, enable=enable, force_n=force, settings=SETTINGS,
                            finger=FingerLoad())


def singles(n):
    """n trials one after another, each its own simulate() call (the single-trial cost,
    timed over as long a stretch as the batch, so that a load on the machine weighs alike)."""
    cmd, enable, force = scenario(n)

    def run():
        for i in range(n):
            simulate(PLATE, cmd[i], enable=enable[i], force_n=force[i], settings=SETTINGS,
                     finger=FingerLoad())
    return run


def no_trace_loop(n):
    """The same loop storing nothing: what the batch costs without its traces."""
    a, kw = kernel_args(n)
    return lambda: kernel.run_batch(*a, **{**kw, "keep_u": False, "keep_v": False})


def round_robin(fns: dict, repeat=7) -> dict:
    """Best time of each function, run in turns so that a varying load hits all alike."""
    for fn in fns.values():
        fn()  # warm-up (compilation or cache load)
    times = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: min(t) for k, t in times.items()}


def python_loop_single():
    a, kw = kernel_args(1)
    return lambda: kernel.run_python(*a, **kw)


def python_control_single():
    """The same plant + four PIs + saturation as a discrete nonlinear I/O system."""
    import control as ct

    cmd, enable, force = scenario(1)
    gains = tune(PLATE, SETTINGS)
    finger = FingerLoad()
    w = 2 * np.pi * 34_200.0
    modes = PLATE.modes
    b1 = (finger.bending_damping_n_s_m_at_1n, finger.longitudinal_damping_n_s_m_at_1n)

    def control_law(x, u):
        # x: [U_B (2), U_L (2), I_B (2), I_L (2)]; u: refs (4), enable (2), force
        v = np.zeros(4)
        integ = x[4:8].copy()
        for m in range(2):
            meas = complex(x[2 * m], x[2 * m + 1])
            if u[4 + m] < 0.5:
                integ[2 * m: 2 * m + 2] = 0
                continue
            mode, g = modes[m], gains[m]
            err = complex(u[2 * m], u[2 * m + 1]) - meas
            ff = 1j * mode.tau_s * (w - mode.omega0_rad_s) / mode.gain_m_s_per_v * meas
            ff += b1[m] * max(u[6], 0) ** finger.force_exponent / mode.force_factor_n_per_v * meas
            i_old = complex(integ[2 * m], integ[2 * m + 1])
            # C(z) = K_P + K_I T/(z - 1): the output uses the integrator before this error
            vv = g.kp_v_s_per_m * err + i_old + ff
            i_new = i_old + g.ki_t_v_s_per_m * err
            if abs(vv) > SETTINGS.voltage_limit_v:
                vv *= SETTINGS.voltage_limit_v / abs(vv)
                i_new = i_old
            integ[2 * m: 2 * m + 2] = i_new.real, i_new.imag
            v[2 * m: 2 * m + 2] = vv.real, vv.imag
        return v, integ

    def update(t, x, u, params):
        v, integ = control_law(x, u)
        nxt = np.empty(8)
        for m in range(2):
            mode = modes[m]
            dtot = mode.damping_n_s_m + b1[m] * max(u[6], 0) ** finger.force_exponent
            lam = complex(-dtot / (2 * mode.modal_mass_kg), -(w - mode.omega0_rad_s))
            e = np.exp(lam * T)
            uu = e * complex(x[2 * m], x[2 * m + 1]) + (e - 1) / lam * (
                mode.force_factor_n_per_v / (2 * mode.modal_mass_kg)) * complex(v[2 * m], v[2 * m + 1])
            nxt[2 * m: 2 * m + 2] = uu.real, uu.imag
        nxt[4:] = integ
        return nxt

    def output(t, x, u, params):
        return x[:4]

    sys_ = ct.nlsys(update, output, inputs=7, outputs=4, states=8, dt=T)
    tt = np.arange(STEPS) * T
    uu = np.vstack([cmd[0].T, enable[0].T.astype(float), force[0][None]])
    return lambda: ct.input_output_response(sys_, tt, uu)


def startup_s() -> float:
    code = ("import time; t0 = time.perf_counter(); import numpy as np; "
            "from psychoclick.physics.loop import simulate; from psychoclick.physics.plate import PlateParameters; "
            "simulate(PlateParameters(), np.zeros((10, 4))); print(time.perf_counter() - t0)")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm the cache
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(out.stdout.strip())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this JSON file")
    ap.add_argument("--quick", action="store_true", help="skip the slow python-control baseline")
    args = ap.parse_args(argv)

    res = round_robin({
        "batch_300_s": run_ours(N_TRIALS),
        "batch_300_float32_s": run_ours(N_TRIALS, trace_dtype=np.float32),
        "batch_300_velocities_only_s": run_ours(N_TRIALS, voltages=False),
        "no_trace_loop_300_s": no_trace_loop(N_TRIALS),
        "singles_300_s": singles(N_TRIALS),
    })
    single = run_ours(1)
    single()
    res["single_trial_s"] = best_of(single, 20)
    carrier = run_ours(N_TRIALS, "carrier")
    carrier()
    res["carrier_batch_300_s"] = best_of(carrier, 3)
    res["startup_s"] = startup_s()
    res["python_loop_single_trial_s"] = best_of(python_loop_single(), 1)
    res["python_control_single_trial_s"] = (float("nan") if args.quick
                                            else best_of(python_control_single(), 1))

    print(f"closed loop, {N_TRIALS} trials x {DURATION_S} s at 10 kHz (both modes, 4 PIs, "
          f"saturation, finger)")
    floor_s = res["no_trace_loop_300_s"]
    # the per-trial comparison uses the 300 single trials timed round-robin with the batches
    single_s = res["singles_300_s"] / N_TRIALS
    print(f"  single trial:            {res['single_trial_s'] * 1e3:8.3f} ms best of 20, "
          f"{single_s * 1e3:.3f} ms each in 300 one after another (target 2 ms)")
    print(f"  no-trace loop of 300:    {floor_s * 1e3:8.1f} ms  ({floor_s / N_TRIALS / single_s:.2f}x "
          f"the single trial per trial)")
    for key, what in (("batch_300_s", "float64 u and v"), ("batch_300_float32_s", "float32 u and v"),
                      ("batch_300_velocities_only_s", "float64 u only")):
        b = res[key]
        print(f"  batch of 300, {what:16s} {b * 1e3:7.1f} ms  = {b / floor_s:.2f}x the no-trace "
              f"loop, per trial {b / N_TRIALS / single_s:.2f}x the single trial "
              f"(target {TARGETS['batch_300_s'] * 1e3:.0f} ms: {b / TARGETS['batch_300_s']:.2f}x of it)")
    print(f"  carrier batch of 300:    {res['carrier_batch_300_s'] * 1e3:8.1f} ms  "
          f"({res['carrier_batch_300_s'] / res['batch_300_s']:.2f}x the averaged batch; target <= 2x)")
    print(f"  start-up (fresh process, cached kernel): {res['startup_s']:.2f} s  (target 1.5 s)")
    print(f"  plain Python loop, one trial: {res['python_loop_single_trial_s']:.2f} s  "
          f"= {res['python_loop_single_trial_s'] / res['single_trial_s']:.0f}x our single trial")
    if not args.quick:
        print(f"  python-control input_output_response, one trial: "
              f"{res['python_control_single_trial_s']:.2f} s  "
              f"= {res['python_control_single_trial_s'] / res['single_trial_s']:.0f}x our single trial")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
