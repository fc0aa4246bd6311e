"""The analysis's label table against psychoclick's stimulus parameters, and its fallback."""

from __future__ import annotations

import pytest

from analysis.labels import STIMULUS_LABELS, parameter_label


def test_every_psychoclick_stimulus_parameter_has_a_label_with_its_unit() -> None:
    # analysis/ must not import psychoclick; the test may, so that the two cannot drift apart.
    from psychoclick.device.trial_spec import STIMULUS_PARAMETERS
    from psychoclick.experiment.schema import PARAMETER_BOUNDS

    assert set(STIMULUS_PARAMETERS) <= set(STIMULUS_LABELS)
    for name, label in STIMULUS_LABELS.items():
        bound = PARAMETER_BOUNDS[name]
        assert label.unit == bound.unit, name
        # A log-scale fit is right exactly when the parameter cannot be negative.
        assert label.positive == (bound.lo >= 0), name


@pytest.mark.parametrize(
    ("name", "axis_label", "scale"),
    [
        ("u_b_m_s", "U_B (m/s)", "log"),
        ("f2_minus_f1_n", "f2 - f1 (N)", "log"),
        ("ellipse_phase_deg", "ellipse phase (deg)", "linear"),
        ("gap_s", "gap (s)", "linear"),  # unknown: unit from the suffix, no sign assumed
        ("rate_n_s", "rate (N/s)", "linear"),
        ("contrast", "contrast", "linear"),
    ],
)
def test_labels_and_scales(name: str, axis_label: str, scale: str) -> None:
    assert parameter_label(name).axis_label == axis_label
    assert parameter_label(name).scale == scale
