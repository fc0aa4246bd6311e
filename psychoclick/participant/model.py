"""The simulated participant: a yes/no answer from the tactile stimulus (paper-notes section 6).

After each press the participant answers "did you feel a click?". The answer follows from
what the fingertip received, never from the condition's name:

    P(yes) = g + (1 - g - l) Phi((ln s - ln theta_p) / sigma_w)

* s, the effective size of the tangential-force change at f2 (N): the measured step
  (:class:`~psychoclick.device.tactile.TactileFeatures`) weighted by its sharpness,
  s = step / (1 + duration / tau_c). A change spread over more than the integration time of
  the rapidly-adapting mechanoreceptors (tau_c = 10 ms, estimate; RA/Pacinian afferents
  respond to transients of a few ms) feels less like a click: this is what makes a slow,
  open-loop reversal weaker than a controlled 2 ms one of the same size. C0 has s = 0.
* theta_p, the participant's threshold (N), log-normal across participants (Monnoyer et al.
  2017: fingertip impedance, hence sensitivity, varies between people with a log-normal
  spread); sigma_w, the width of the psychometric function in ln units (Weber-like
  discrimination, Gueorguiev et al. 2017: ~11 % for friction changes; wider here because a
  yes/no task adds criterion noise);
* g, the false-alarm rate (a "yes" with no stimulus: the press itself, expectation), and l,
  the lapse rate (a miss whatever the stimulus), both Beta-distributed across participants.

Defaults are the calibration of ``psychoclick calibrate`` on the paper's Table 1, stored
in ``psychoclick/participant/data/population_paper.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass

from psychoclick.device.press_model import PressProfile
from psychoclick.errors import require


def effective_stimulus_n(step_n, duration_s, integration_time_s: float):
    """s = step / (1 + duration / tau_c), element-wise (module docstring)."""
    import numpy as np

    return np.asarray(step_n) / (1.0 + np.asarray(duration_s) / integration_time_s)


def p_yes(s_n, threshold_n, width, false_alarm, lapse):
    """The psychometric function (module docstring), element-wise with broadcasting: the one
    implementation, for a trial, a session and the calibration's banks. s = 0 gives exactly
    the false-alarm rate."""
    import numpy as np
    from scipy.special import ndtr

    s = np.asarray(s_n, dtype=float)
    with np.errstate(divide="ignore"):
        z = (np.log(np.where(s > 0, s, 1.0)) - np.log(threshold_n)) / width
    phi = np.where(s > 0, ndtr(z), 0.0)
    return false_alarm + (1.0 - false_alarm - lapse) * phi


@dataclass(frozen=True, kw_only=True)
class Participant:
    """One simulated person: psychometric parameters and a typical press."""

    id: str
    threshold_n: float
    width: float
    false_alarm: float
    lapse: float
    integration_time_s: float
    press: PressProfile

    def __post_init__(self) -> None:
        require(self.threshold_n > 0, f"'threshold_n' must be > 0 (got threshold_n={self.threshold_n})")
        require(self.width > 0, f"'width' must be > 0 (got width={self.width})")
        require(0 <= self.false_alarm and 0 <= self.lapse and self.false_alarm + self.lapse < 1,
                f"'false_alarm' + 'lapse' must be in [0, 1) (got false_alarm={self.false_alarm}, "
                f"lapse={self.lapse})")

    def stimulus(self, f) -> float:
        """The effective stimulus s (N) of a trial's tactile features."""
        return float(effective_stimulus_n(f.lateral_step_n, f.lateral_step_duration_s,
                                          self.integration_time_s))

    def p_yes(self, f) -> float:
        """P(yes) for a trial's tactile features (:func:`p_yes`)."""
        return float(p_yes(self.stimulus(f), self.threshold_n, self.width, self.false_alarm,
                           self.lapse))
