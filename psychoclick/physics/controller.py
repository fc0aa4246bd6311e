"""The discrete PI controller in the rotating (d,q) frame (paper section 3).

Per mode and axis the plant at resonance is U/V = G / (tau s + 1) (eq. 13, G = N/D,
tau = 2M/D). The PI C(s) = K_P + K_I/s cancels the pole and sets a first-order closed loop
with a 5 % response time t_r (eqs. 14-15, corrected in paper-notes section 3):

    K_P = 3 tau / (G t_r),    K_I = K_P / tau

(the paper prints K_I = tau K_P, the inverse, and omits G in K_P). The DSP samples at 100 us,
so we design in discrete time. The ZOH plant is U[k+1] = a U[k] + (1 - a) G V[k] with
a = exp(-T/tau); the PI with a forward integrator, C(z) = K_P + K_I T/(z - 1) =
K_P (z - a')/(z - 1), cancels the plant pole exactly when K_I T = K_P (1 - a). The loop is then
K_P (1 - a) G / (z - 1) and the closed loop a single pole p = 1 - K_P (1 - a) G; choosing
p = 0.05^(T / t_r) makes the error 5 % after exactly t_r. As T -> 0 these reduce to the
continuous formulas above; :func:`continuous_gains` gives those for comparison.

In the time domain (what the kernel runs): V[k] = K_P e[k] + I[k], I[k+1] = I[k] + K_I T e[k];
the output uses the integrator before this period's error is added (adding it first would be
K_P + K_I T z/(z - 1), whose zero misses the pole and leaves a slow closed-loop pole).

The voltage limit applies to the magnitude of the mode's (d,q) voltage vector (the drive's
amplitude). Anti-windup is conditional integration: while the output saturates the
integrator is frozen (and kept within the limit), so a saturated transient leaves no wind-up
to overshoot with on recovery.

Decoupling (ours, off in the paper): the cross-coupling terms of eq. 8, +-2 M dw U, are
cancelled by a feed-forward V_ff = j (2 M dw / N) U_measured, as in dq current control of a
synchronous motor. 2M/N = tau/G does not depend on the finger's damping, so the cancellation
holds under load.

Load compensation (ours): the finger adds damping b(F) (see :mod:`psychoclick.physics.finger`),
which moves the plant pole away from the PI zero; the closed loop then keeps a slow pole
near that zero and creeps the last few percent in 5-10 ms instead of 2 ms. The DSP measures
the normal force anyway (the click logic needs it), so ``load_compensation`` adds the
feed-forward V_ff = b_hat(F) U_measured / N from the controller's own finger model, which
restores the nominal plant. With a wrong finger model the residual mismatch is what slows
the loop (``psychoclick control`` reports both).

Computation delay: the DSP computes V[k] from U[k] within the same 100 us period, which is
how the paper's 2 ms without overshoot comes out; ``computation_delay=True`` applies V[k]
one period later instead (a slower DSP), which the tuning does not compensate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from psychoclick.errors import require
from psychoclick.physics.plate import ModeParameters, PlateParameters

#: The paper's DSP period (section 3.1) and the force sampling rate (section 4).
SAMPLE_PERIOD_S = 100e-6
#: Default 5 % response time (paper section 3.1).
RESPONSE_TIME_S = 2e-3
#: Default drive amplitude limit per mode, V (ours: the paper's Fig. 8 peaks near 100 V).
VOLTAGE_LIMIT_V = 150.0


@dataclass(frozen=True, kw_only=True)
class ControllerSettings:
    """Options of the (d,q) controller; defaults are the paper's controller."""

    response_time_s: float = RESPONSE_TIME_S
    sample_period_s: float = SAMPLE_PERIOD_S
    voltage_limit_v: float = VOLTAGE_LIMIT_V
    decoupling: bool = False
    load_compensation: bool = False
    computation_delay: bool = False
    anti_windup: bool = True

    def __post_init__(self) -> None:
        require(self.sample_period_s > 0,
                f"'sample_period_s' must be > 0 (got sample_period_s={self.sample_period_s})")
        require(self.response_time_s >= 2 * self.sample_period_s,
                f"'response_time_s' must be at least two sample periods "
                f"(got response_time_s={self.response_time_s}, sample_period_s={self.sample_period_s})")
        require(self.voltage_limit_v > 0,
                f"'voltage_limit_v' must be > 0 (got voltage_limit_v={self.voltage_limit_v})")


@dataclass(frozen=True, kw_only=True)
class PIGains:
    """Discrete PI of one mode (both axes): V[k] = K_P e[k] + I[k], I[k+1] = I[k] + K_I T e[k]."""

    kp_v_s_per_m: float
    ki_v_per_m: float  # K_I in V/(m/s)/s, i.e. V/m
    sample_period_s: float

    @property
    def ki_t_v_s_per_m(self) -> float:
        """K_I T, the integrator's increment per unit error."""
        return self.ki_v_per_m * self.sample_period_s


def continuous_gains(mode: ModeParameters, response_time_s: float) -> tuple[float, float]:
    """(K_P, K_I) of the corrected eq. 15: K_P = 3 tau/(G t_r), K_I = K_P/tau."""
    kp = 3 * mode.tau_s / (mode.gain_m_s_per_v * response_time_s)
    return kp, kp / mode.tau_s


def tune_mode(mode: ModeParameters, settings: ControllerSettings) -> PIGains:
    """Pole-cancelling discrete PI for one mode (module docstring)."""
    t = settings.sample_period_s
    a = math.exp(-t / mode.tau_s)
    p = 0.05 ** (t / settings.response_time_s)
    kp = (1 - p) / ((1 - a) * mode.gain_m_s_per_v)
    ki_t = kp * (1 - a)
    return PIGains(kp_v_s_per_m=kp, ki_v_per_m=ki_t / t, sample_period_s=t)


def tune(plate: PlateParameters, settings: ControllerSettings) -> tuple[PIGains, PIGains]:
    """Gains for (bending, longitudinal), from the plate the controller believes in."""
    return tune_mode(plate.bending, settings), tune_mode(plate.longitudinal, settings)
