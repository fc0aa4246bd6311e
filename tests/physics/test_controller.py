"""The discrete PI controller and the paper's control experiments (issue 2 acceptance)."""

import numpy as np
import pytest
from scipy import signal

from psychoclick.device.trial_spec import CONTROLLERS
from psychoclick.physics.control_experiments import (
    FINGER_FORCE_N,
    closed_loop_resonance,
    off_resonance,
    reversal,
    run_all,
)
from psychoclick.physics.controller import ControllerSettings, continuous_gains, tune_mode
from psychoclick.physics.finger import NO_FINGER, FingerLoad
from psychoclick.physics.loop import simulate
from psychoclick.physics.plate import PlateParameters
from psychoclick.physics.step_metrics import step_metrics

PLATE = PlateParameters()
T = 100e-6
T_R = 2e-3


@pytest.fixture(scope="module")
def metrics():
    return run_all(PLATE, controllers=CONTROLLERS)[0]


def _closed_loop_ss(mode, drive_hz, settings, b_n_s_m=0.0, bhat_n_s_m=0.0):
    """The linear closed loop of one mode as a real discrete state-space system, built here
    from the plate's eq. 8 and the documented PI, independently of the kernel.

    State [U_d, U_q, I_d, I_q], input the set-point [r_d, r_q], output [U_d, U_q, V_d, V_q].
    Plant (exact ZOH of eq. 8 with the finger's damping b): U+ = e U + g V,
    e = exp(l T), g = (e - 1)/l N/(2M), l = -(D + b)/(2M) - j dw.
    PI C(z) = K_P + K_I T/(z - 1): V = K_P (r - U) + I + F U, I+ = I + K_I T (r - U), with the
    feed-forward F = j 2M dw/N (decoupling) + b_hat/N (load compensation).
    """
    g_pi = tune_mode(mode, settings)
    kp, kit = g_pi.kp_v_s_per_m, g_pi.ki_t_v_s_per_m
    m, d, n = mode.modal_mass_kg, mode.damping_n_s_m, mode.force_factor_n_per_v
    dw = 2 * np.pi * drive_hz - mode.omega0_rad_s
    lam = -(d + b_n_s_m) / (2 * m) - 1j * dw
    e = np.exp(lam * T)
    g = (e - 1) / lam * n / (2 * m)
    f = (1j * 2 * m * dw / n if settings.decoupling else 0) + (
        bhat_n_s_m / n if settings.load_compensation else 0)

    def real(c):  # the real 2x2 matrix of multiplication by the complex c
        return np.array([[c.real, -c.imag], [c.imag, c.real]])

    eye = np.eye(2)
    a_uu = real(e + g * (f - kp))
    a = np.block([[a_uu, real(g)], [-kit * eye, eye]])
    b = np.vstack([kp * real(g), kit * eye])
    c = np.block([[eye, np.zeros((2, 2))], [real(f - kp), eye]])
    dd = np.vstack([np.zeros((2, 2)), kp * eye])
    return signal.StateSpace(a, b, c, dd, dt=T)


def _linear_response(exp, settings, finger, force_n, drive_hz):
    """(u, v), each (T, 4): the closed forms of both modes for the experiment's set-points."""
    cmd = exp.target
    u = np.empty_like(cmd)
    v = np.empty_like(cmd)
    b = finger.damping_n_s_m(force_n)
    for k, mode in enumerate(PLATE.modes):
        ss = _closed_loop_ss(mode, drive_hz, settings, float(b[k]), float(b[k]))
        _, y, _ = signal.dlsim(ss, cmd[:, 2 * k: 2 * k + 2])
        u[:, 2 * k: 2 * k + 2], v[:, 2 * k: 2 * k + 2] = y[:, :2], y[:, 2:]
    return u, v


@pytest.mark.parametrize("mode", [0, 1])
def test_pi_zero_cancels_the_plant_pole(mode):
    """The closed loop at resonance has exactly two poles per axis: the plant pole a, which
    the PI zero cancels (unobservable from the set-point), and p = 0.05^(T/t_r)."""
    m = PLATE.modes[mode]
    ss = _closed_loop_ss(m, m.resonance_hz, ControllerSettings())
    poles = np.sort(np.linalg.eigvals(ss.A).real)
    a, p = np.exp(-T / m.tau_s), 0.05 ** (T / T_R)
    np.testing.assert_allclose(poles, np.sort([a, a, p, p]), rtol=0, atol=1e-9)
    g = tune_mode(m, ControllerSettings())
    # the zero of K_P + K_I T/(z - 1) = K_P (z - (1 - K_I T/K_P))/(z - 1)
    assert 1 - g.ki_t_v_s_per_m / g.kp_v_s_per_m == pytest.approx(a, rel=1e-14)


@pytest.mark.parametrize("mode", [0, 1])
def test_closed_loop_at_resonance_is_the_first_order_closed_form(mode):
    """U[k0 + j] = S (1 - p^j): the error is exactly 5 % after t_r, and zero in steady state."""
    exp = closed_loop_resonance(PLATE, mode)
    u = exp.result.u_m_s[0, :, 2 * mode]
    k0 = int(round(exp.t_step_s / T))
    j = np.arange(u.size - k0)
    exact = 0.6 * (1 - (0.05 ** (T / T_R)) ** j)
    np.testing.assert_allclose(u[k0:], exact, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(u[:k0], 0.0)
    np.testing.assert_allclose(exp.result.u_m_s[0, :, 2 * mode + 1], 0.0, atol=1e-12)


def test_discrete_gains_tend_to_the_corrected_eq_15():
    mode = PLATE.bending
    kp_c, ki_c = continuous_gains(mode, 2e-3)
    assert kp_c == pytest.approx(3 * mode.tau_s / (mode.gain_m_s_per_v * 2e-3))
    g = tune_mode(mode, ControllerSettings(sample_period_s=1e-7))
    # the exact 5 % factor is ln 20 = 2.996, which the paper rounds to 3
    assert g.kp_v_s_per_m == pytest.approx(kp_c * np.log(20) / 3, rel=1e-4)
    assert g.ki_v_per_m == pytest.approx(ki_c * np.log(20) / 3, rel=1e-4)
    # K_I = K_P / tau (the paper's eq. 15 prints the inverse)
    assert ki_c == pytest.approx(kp_c / mode.tau_s)


@pytest.mark.parametrize("mode", ["bending", "longitudinal"])
def test_closed_loop_at_resonance_meets_the_paper(metrics, mode):
    m = metrics["closed_loop_resonance"][mode]
    assert m["settling_time_s"] == pytest.approx(T_R, rel=0.005)
    assert m["overshoot_pct"] == 0.0
    assert m["steady_state_error_pct"] <= 1e-4


@pytest.mark.parametrize("decoupling", [False, True])
def test_fig_9_equals_the_linear_closed_loop(decoupling):
    """Both modes at 34.2 kHz: the kernel's traces and metrics are those of the closed loop
    built from eq. 8 and the PI (scipy.signal.dlsim), to rounding."""
    s = ControllerSettings(decoupling=decoupling)
    exp = off_resonance(PLATE, decoupling=decoupling)
    u, v = _linear_response(exp, s, NO_FINGER, 0.0, exp.drive_frequency_hz)
    assert np.abs(v).max() < s.voltage_limit_v  # linear: no saturation
    np.testing.assert_allclose(exp.result.u_m_s[0], u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(exp.result.v_v[0], v, rtol=0, atol=1e-9)
    ref = step_metrics(exp.result.t_s, u, exp.target, v, t_step_s=exp.t_step_s)
    assert exp.metrics.settling_time_s == pytest.approx(ref.settling_time_s, rel=1e-9)
    assert exp.metrics.overshoot_pct == pytest.approx(ref.overshoot_pct, rel=1e-6, abs=1e-9)
    assert exp.metrics.steady_state_error_pct == pytest.approx(ref.steady_state_error_pct,
                                                              rel=1e-6, abs=1e-9)
    if decoupling:
        # the feed-forward cancels eq. 8's coupling but for its ZOH residue: t_r within 0.5 %
        assert exp.metrics.settling_time_s == pytest.approx(T_R, rel=0.005)
    else:
        # the paper's PI on the detuned plant keeps a slow complex pole pair (Fig. 9)
        assert exp.metrics.settling_time_s > 6 * T_R


@pytest.mark.parametrize("force_n, load_compensation", [(0.0, True), (FINGER_FORCE_N, True),
                                                        (FINGER_FORCE_N, False)])
def test_reversal_equals_the_linear_closed_loop(force_n, load_compensation):
    """Fig. 11 (decoupled, with or without the finger's load compensation) against the
    closed loop of the loaded plate, built in the test."""
    s = ControllerSettings(decoupling=True, load_compensation=load_compensation)
    finger = FingerLoad()
    exp = reversal(PLATE, finger_force_n=force_n, settings=s, finger=finger)
    u, v = _linear_response(exp, s, finger, force_n, exp.drive_frequency_hz)
    assert np.abs(v).max() < s.voltage_limit_v
    np.testing.assert_allclose(exp.result.u_m_s[0], u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(exp.result.v_v[0], v, rtol=0, atol=1e-9)
    ref = step_metrics(exp.result.t_s, u, exp.target, v, t_step_s=exp.t_step_s)
    assert exp.metrics.settling_time_s == pytest.approx(ref.settling_time_s, rel=1e-9)
    assert exp.metrics.steady_voltage_v == pytest.approx(ref.steady_voltage_v, rel=1e-9)
    if load_compensation:
        assert exp.metrics.settling_time_s == pytest.approx(T_R, rel=0.005)
    else:
        # the uncompensated finger moves the plant pole off the PI zero: a slow tail
        assert exp.metrics.settling_time_s > 2 * T_R


def test_off_resonance_paper_controller_is_clearly_slower(metrics):
    res = metrics["closed_loop_resonance"]["bending"]["settling_time_s"]
    assert metrics["off_resonance"]["paper"]["settling_time_s"] >= 2 * res


def test_decoupling_restores_2_ms(metrics):
    assert metrics["off_resonance"]["psychoclick"]["settling_time_s"] == pytest.approx(T_R, rel=0.005)
    ours = metrics["reversal"]["psychoclick"]
    assert ours["no_finger"]["settling_time_s"] == pytest.approx(T_R, rel=0.005)
    assert ours["finger"]["settling_time_s"] == pytest.approx(T_R, rel=0.005)


def test_the_paper_controller_reverses_slowly_on_its_cross_coupled_component(metrics):
    """Issue 24 item 10: Fig. 11 under the paper's PI as published. The driven U_Bq settles in
    4.5 ms (6.8 ms with a finger), but U_Bd, which should stay 0, takes 12.5 (13.6) ms: the
    reversal is not the paper's 2 ms under its own controller."""
    paper = metrics["reversal"]["paper"]
    for run, slowest_ms, bq_ms in (("no_finger", 12.51, 4.51), ("finger", 13.61, 6.78)):
        m = paper[run]
        assert m["slowest_component"] == "bd"
        assert m["settling_time_s"] * 1e3 == pytest.approx(slowest_ms, abs=0.01)
        assert m["settling_time_by_component_s"]["bq"] * 1e3 == pytest.approx(bq_ms, abs=0.02)
    # both controllers are named in metrics.json with their settings
    assert metrics["controllers"]["paper"]["decoupling"] is False
    assert metrics["controllers"]["psychoclick"] == {
        "response_time_s": T_R, "decoupling": True, "load_compensation": True}


def test_finger_needs_more_voltage_and_error_stays_small(metrics):
    for controller in ("paper", "psychoclick"):
        fin, free = (metrics["reversal"][controller][k] for k in ("finger", "no_finger"))
        assert fin["steady_voltage_v"] > free["steady_voltage_v"]
        assert fin["steady_state_error_pct"] <= 0.5


def test_without_the_load_compensation_the_finger_slows_the_reversal(metrics):
    assert metrics["reversal"]["decoupling_only"]["finger"]["settling_time_s"] > 2 * T_R


@pytest.mark.parametrize("mode", ["bending", "longitudinal"])
def test_open_loop_settling_is_three_tau(metrics, mode):
    tau = getattr(PLATE, mode).tau_s
    # 5 % of a first-order step: 3 tau (= ln 20 tau); not the paper's 8 / 7 ms (plate docstring)
    assert metrics["open_loop"][mode]["settling_time_s"] == pytest.approx(np.log(20) * tau, rel=0.03)


def test_fidelities_agree(metrics):
    assert metrics["fidelity"]["max_relative_error"] <= 0.02
    assert metrics["fidelity"]["steady_state_relative_error"] <= 0.005


@pytest.mark.parametrize("f_hz, decoupling", [(34_100, False), (34_200, True), (34_200, False)])
def test_averaged_and_carrier_agree_after_half_a_millisecond(f_hz, decoupling):
    cmd = np.zeros((300, 4))
    cmd[10:, 1] = 0.3
    cmd[10:, 2] = 0.3
    s = ControllerSettings(decoupling=decoupling)
    a = simulate(PLATE, cmd, drive_frequency_hz=f_hz, settings=s)
    c = simulate(PLATE, cmd, drive_frequency_hz=f_hz, settings=s, fidelity="carrier")
    after = slice(10 + 5, None)
    assert np.abs(a.u_m_s[0, after] - c.u_m_s[0, after]).max() <= 0.02 * 0.3
    assert np.abs(a.u_m_s[0, -1] - c.u_m_s[0, -1]).max() <= 0.005 * 0.3


def _saturating_run(anti_windup: bool):
    """A 2.5 m/s step at the bending resonance: K_P e starts at 340 V, far past the 150 V
    limit, although the steady state needs only 54 V; the voltage saturates for a while."""
    cmd = np.zeros((400, 4))
    cmd[10:, 0] = 2.5
    enable = np.zeros((400, 2), bool)
    enable[:, 0] = True
    return simulate(PLATE, cmd, enable=enable, drive_frequency_hz=PLATE.bending.resonance_hz,
                    settings=ControllerSettings(anti_windup=anti_windup))


def test_saturation_limits_the_voltage_vector_and_anti_windup_prevents_overshoot():
    on, off = _saturating_run(True), _saturating_run(False)
    for run in (on, off):
        vmag = np.hypot(run.v_v[0, :, 0], run.v_v[0, :, 1])
        assert vmag.max() == pytest.approx(150)
        assert vmag.max() <= 150 + 1e-9
    over_on = on.u_m_s[0, :, 0].max() / 2.5 - 1
    over_off = off.u_m_s[0, :, 0].max() / 2.5 - 1
    assert over_on <= 0.01  # no wind-up overshoot on recovery
    assert over_off >= 0.03  # without anti-windup the integrator overshoots


def test_anti_windup_freezes_the_integrator_then_the_loop_is_linear_again():
    """Conditional integration: while the voltage saturates the integrator keeps its value
    (0 from rest), so from the first unsaturated step on, the trace is the linear closed
    loop started from the measured velocity and a zero integrator (dlsim, to rounding), and
    it approaches the set-point from below, monotonically."""
    run = _saturating_run(True)
    mode = PLATE.bending
    vmag = np.hypot(run.v_v[0, :, 0], run.v_v[0, :, 1])
    saturated = np.flatnonzero(vmag >= 150 - 1e-9)
    assert saturated[0] == 10 and saturated.size == saturated[-1] - 9  # one stretch from the step
    k1 = saturated[-1] + 1
    ss = _closed_loop_ss(mode, mode.resonance_hz, ControllerSettings())
    x0 = np.r_[run.u_m_s[0, k1, :2], 0.0, 0.0]
    _, y, _ = signal.dlsim(ss, run.command[0, k1:, :2], x0=x0)
    np.testing.assert_allclose(run.u_m_s[0, k1:, :2], y[:, :2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.v_v[0, k1:, :2], y[:, 2:], rtol=0, atol=1e-9)
    u = run.u_m_s[0, 10:, 0]
    assert np.all(np.diff(u) >= 0) and u.max() <= 2.5
