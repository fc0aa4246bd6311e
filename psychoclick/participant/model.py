"""The simulated participant: a yes/no answer from the tactile events of a press.

After each press the participant answers "did you feel a click?". The answer follows from
what the fingertip received, never from the condition's name. A press has up to two
tactile events the model uses (:class:`~psychoclick.device.tactile.TactileFeatures`):

* the switch-on at f1 (``onset_step_n``): in C1 both modes start, friction drops and the
  ellipse starts pushing (~52 mN at 0.4 N); nothing happens there in C2 or C0;
* the change at f2 (``lateral_step_n``): the reversal of the ellipse in C1 (~110 mN), the
  switch-on of bending alone in C2 (the released shear, ~28 mN); nothing in C0.

Each event i is detected independently with probability Phi((ln s_i - ln theta_p) / sigma_w)
and the participant says yes when any is (probability summation over time, Quick 1974;
Watson 1979; for touch, Gescheider et al. 1999). So

    P(yes) = g + (1 - g - l) (1 - prod_i (1 - Phi((ln s_i - ln theta_p) / sigma_w)))

Why the onset counts as a click: the paper's own principle (section 1) is that the sudden
friction drop at a force threshold, which releases the stresses stored in the pulp, *is*
perceived as a click; C2 is exactly that event, at f2. Counting only the f2 event (the
model before issue 17) ignored C1's onset, twice C2's whole stimulus. Why the release (the
drive turning off below 0.2 N) does not count: in C2 it is ~7 mN spread over ~7 ms
(effective ~3.5 mN, a tenth of the median threshold); in C1 it is larger (~26 mN in 2 ms:
the free ring-down of the two modes at their own frequencies swings the ellipse), but it
comes ~1 s after a 110 mN reversal, so it would change P(yes) only where both earlier
events were missed (< 0.5 % of C1 trials for the median participant). It also comes while
the finger lifts off, when tactile detection is gated by the movement (Chapman et al. 1987;
Williams et al. 1998), and simulating each press to its release would multiply the cost of
the calibration's feature path (which stops 10 ms after f2) about tenfold. docs/model.md
gives the numbers; tests/participant checks them on simulated presses.

* s_i, the effective size of an event (N): the measured step weighted by its sharpness,
  s = step / (1 + duration / tau_c). A change spread over more than the integration time of
  the rapidly-adapting mechanoreceptors (tau_c = 10 ms, estimate; RA/Pacinian afferents
  respond to transients of a few ms) feels less like a click: this is what makes a slow,
  open-loop reversal weaker than a controlled 2 ms one of the same size. C0 has s = 0.
* theta_p, the participant's threshold (N), log-normal across participants (Monnoyer et al.
  2017: fingertip impedance, hence sensitivity, varies between people with a log-normal
  spread); sigma_w, the width of the psychometric function in ln units (Weber-like
  discrimination, Gueorguiev et al. 2017: ~11 % for friction changes; wider here because a
  yes/no task adds criterion noise: fitted);
* g, the false-alarm rate (a "yes" with no stimulus: the press itself, expectation), and l,
  the lapse rate (a miss whatever the stimulus), both Beta-distributed across participants.

Defaults are the calibration of ``psychoclick calibrate`` on the paper's Table 1, stored
in ``psychoclick/participant/data/population_paper.yaml``.

Two intervals (2IFC, :func:`p_correct_2ifc`). The yes/no rule above is exactly a criterion
on a latent evidence: with probability l a lapse (no), else the evidence of the press is
E = max(z_0 + e_0, max_i (z_i + e_i)), e iid N(0, 1), z_i = (ln s_i - ln theta_p) / sigma_w,
and the answer is yes when E > 0, where z_0 = Phi^-1(g / (1 - l)) is the evidence every
press carries without a stimulus (what makes the false alarms: P(z_0 + e_0 > 0) is g of
the attended presses). Then P(yes) = (1 - l) P(E > 0) = g + (1 - g - l)(1 - prod(1 - Phi_i)),
the formula above. Given two presses, the same participant names the interval with the
larger evidence (a difference-of-evidence rule: interval 1 when E_1 - E_2 > 0), and guesses
on a lapse: P(correct) = l / 2 + (1 - l) P(E_s > E_r), s the stimulus interval, r the
reference. Two blank presses give 1/2; a stimulus far above threshold 1 - l / 2.
"""

from __future__ import annotations

from dataclasses import dataclass

from psychoclick.device.press_model import PressProfile
from psychoclick.errors import require

#: the events the decision uses, in the order of :func:`event_stimuli_n`'s last axis:
#: (feature holding the step size, feature holding its 10-90 % duration)
EVENTS: tuple[tuple[str, str], ...] = (("onset_step_n", "onset_step_duration_s"),
                                       ("lateral_step_n", "lateral_step_duration_s"))


def effective_stimulus_n(step_n, duration_s, integration_time_s: float):
    """s = step / (1 + duration / tau_c), element-wise (module docstring)."""
    import numpy as np

    return np.asarray(step_n) / (1.0 + np.asarray(duration_s) / integration_time_s)


def event_stimuli_n(column, integration_time_s: float):
    """The effective sizes of the events of :data:`EVENTS`, stacked on a last axis (..., 2);
    ``column(name)`` returns a feature by name (a scalar or an array of trials)."""
    import numpy as np

    return np.stack([effective_stimulus_n(column(step), column(dur), integration_time_s)
                     for step, dur in EVENTS], axis=-1)


def detection(s_n, threshold_n, width):
    """Phi((ln s - ln theta) / sigma_w) element-wise; exactly 0 for s = 0 (no event)."""
    import numpy as np
    from scipy.special import ndtr

    s = np.asarray(s_n, dtype=float)
    with np.errstate(divide="ignore"):
        z = (np.log(np.where(s > 0, s, 1.0)) - np.log(threshold_n)) / width
    return np.where(s > 0, ndtr(z), 0.0)


def p_yes(s_n, threshold_n, width, false_alarm, lapse):
    """The psychometric function of one event, element-wise with broadcasting. s = 0 gives
    exactly the false-alarm rate. ``p_yes(s, ...) == p_yes_events(s[..., None], ...)``."""
    return false_alarm + (1.0 - false_alarm - lapse) * detection(s_n, threshold_n, width)


def p_yes_events(events_n, threshold_n, width, false_alarm, lapse):
    """P(yes) of trials with several events (module docstring): ``events_n`` (..., E), the
    parameters broadcast against its leading axes. The one implementation, for a trial, a
    session and the calibration's banks."""
    import numpy as np

    e = np.asarray(events_n, dtype=float)
    miss = np.prod(1.0 - detection(e, np.asarray(threshold_n)[..., None],
                                   np.asarray(width)[..., None]), axis=-1)
    return false_alarm + (1.0 - false_alarm - lapse) * (1.0 - miss)


def evidence_floor(false_alarm: float, lapse: float) -> float:
    """z_0 = Phi^-1(g / (1 - l)): the evidence of a press without a stimulus (-inf if g = 0)."""
    from scipy.special import ndtri

    return float(ndtri(false_alarm / (1.0 - lapse)))


def p_greater_evidence(z_first, z_second) -> float:
    """P(E_1 > E_2) for E_k = max_i (z_ki + e_ki), e iid N(0, 1), by quadrature of
    F_2 dF_1 (F_k(x) = prod_i Phi(x - z_ki)); a press without a finite z (no event, no
    floor) has E = -inf: two such give 1/2 (a guess)."""
    import numpy as np
    from scipy.special import ndtr

    a = np.asarray([z for z in np.ravel(z_first) if np.isfinite(z)], dtype=float)
    b = np.asarray([z for z in np.ravel(z_second) if np.isfinite(z)], dtype=float)
    if a.size == 0 or b.size == 0:
        return 0.5 if a.size == b.size else float(a.size > 0)
    both = np.concatenate([a, b])
    x = np.linspace(both.min() - 9.0, both.max() + 9.0, 8193)
    cdf_1 = np.prod(ndtr(x[:, None] - a[None, :]), axis=1)
    cdf_2 = np.prod(ndtr(x[:, None] - b[None, :]), axis=1)
    # the Stieltjes integral of F_2 dF_1 on the grid, F_2 at each step's midpoint
    return float(np.sum(0.5 * (cdf_2[1:] + cdf_2[:-1]) * np.diff(cdf_1)))


def p_correct_2ifc(stimulus_events_n, reference_events_n, threshold_n: float, width: float,
                   false_alarm: float, lapse: float) -> float:
    """P(the answer names the stimulus interval) of a 2IFC trial (module docstring): the
    effective sizes (N) of each interval's events (0 for none)."""
    import numpy as np

    floor = evidence_floor(false_alarm, lapse)

    def z(events):
        s = np.asarray(events, dtype=float).ravel()
        s = s[s > 0]
        return np.concatenate([(np.log(s) - np.log(threshold_n)) / width, [floor]])

    return lapse / 2 + (1.0 - lapse) * p_greater_evidence(z(stimulus_events_n),
                                                          z(reference_events_n))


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

    def events(self, f):
        """The effective sizes (N) of a trial's events, (onset at f1, change at f2)."""
        return event_stimuli_n(lambda name: getattr(f, name), self.integration_time_s)

    def stimulus(self, f) -> float:
        """The effective stimulus (N) of a trial: its largest event (the ``stimulus_n``
        column of a session)."""
        return float(self.events(f).max())

    def p_yes(self, f) -> float:
        """P(yes) for a trial's tactile features (:func:`p_yes_events`)."""
        return float(p_yes_events(self.events(f), self.threshold_n, self.width,
                                  self.false_alarm, self.lapse))

    def p_correct(self, stimulus_features, reference_features) -> float:
        """P(correct) of a 2IFC trial: the stimulus interval's and the reference interval's
        tactile features (:func:`p_correct_2ifc`)."""
        return p_correct_2ifc(self.events(stimulus_features), self.events(reference_features),
                              self.threshold_n, self.width, self.false_alarm, self.lapse)
