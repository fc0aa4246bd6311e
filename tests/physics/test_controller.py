"""The discrete PI controller and the paper's control experiments (issue 2 acceptance)."""

import numpy as np
import pytest

from psychoclick.physics.control_experiments import run_all
from psychoclick.physics.controller import ControllerSettings, continuous_gains, tune_mode
from psychoclick.physics.loop import simulate
from psychoclick.physics.plate import PlateParameters

PLATE = PlateParameters()


@pytest.fixture(scope="module")
def metrics():
    return run_all(PLATE)[0]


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
    assert m["settling_time_s"] == pytest.approx(2e-3, rel=0.10)
    assert m["overshoot_pct"] <= 1.0
    assert m["steady_state_error_pct"] <= 0.5


def test_off_resonance_paper_controller_is_clearly_slower(metrics):
    res = metrics["closed_loop_resonance"]["bending"]["settling_time_s"]
    assert metrics["off_resonance"]["coupled"]["settling_time_s"] >= 2 * res


def test_decoupling_restores_2_ms(metrics):
    assert metrics["off_resonance"]["decoupled"]["settling_time_s"] <= 2.2e-3
    assert metrics["reversal"]["no_finger"]["settling_time_s"] <= 2.2e-3
    assert metrics["reversal"]["finger"]["settling_time_s"] <= 2.2e-3


def test_finger_needs_more_voltage_and_error_stays_small(metrics):
    fin, free = metrics["reversal"]["finger"], metrics["reversal"]["no_finger"]
    assert fin["steady_voltage_v"] > free["steady_voltage_v"]
    assert fin["steady_state_error_pct"] <= 0.5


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
