"""Display names, units and domains of the stimulus parameters a design can vary.

The one table the report's axis labels, tables and fit scales read, so that a figure says
"U_B (m/s)" where ``trials.csv`` says ``u_b_m_s``. It lives here rather than being imported
from ``psychoclick.device.trial_spec.STIMULUS_PARAMETERS`` because the analysis must run on
any ``trials.csv`` (docs/data-format.md) without psychoclick; tests/analysis/test_labels.py
checks that it covers psychoclick's parameters with the units and lower bounds of
``psychoclick.experiment.schema.PARAMETER_BOUNDS``, so the two cannot drift apart. A name not
in the table is labelled from its SI suffix (the project's naming rule: ``_m_s``, ``_n``,
``_s``, ``_hz``, ``_deg``) and fitted on the linear scale, which assumes nothing about its sign.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class ParameterLabel:
    """How a stimulus parameter is shown, and whether its values are positive by nature."""

    symbol: str  # as the paper writes it, e.g. "U_B"
    unit: str  # SI unit, "" for a dimensionless parameter
    positive: bool  # an amplitude, force, duration or frequency: fitted on a log scale

    @property
    def axis_label(self) -> str:
        """``"U_B (m/s)"``; the bare symbol without a unit."""
        return f"{self.symbol} ({self.unit})" if self.unit else self.symbol

    @property
    def scale(self) -> str:
        """The psychometric fit's scale: "log" keeps a positive parameter's intervals above 0."""
        return "log" if self.positive else "linear"


#: psychoclick's stimulus parameters (psychoclick/device/trial_spec.py, paper section 3)
STIMULUS_LABELS: dict[str, ParameterLabel] = {
    "u_b_m_s": ParameterLabel(symbol="U_B", unit="m/s", positive=True),  # bending set-point
    "u_l_m_s": ParameterLabel(symbol="U_L", unit="m/s", positive=True),  # longitudinal set-point
    "u_m_s": ParameterLabel(symbol="U_B = U_L", unit="m/s", positive=True),  # both set-points
    "f1_n": ParameterLabel(symbol="f1", unit="N", positive=True),
    "f2_n": ParameterLabel(symbol="f2", unit="N", positive=True),
    "release_n": ParameterLabel(symbol="release force", unit="N", positive=True),
    "f2_minus_f1_n": ParameterLabel(symbol="f2 - f1", unit="N", positive=True),
    "inversion_delay_s": ParameterLabel(symbol="inversion delay", unit="s", positive=True),
    "drive_frequency_hz": ParameterLabel(symbol="drive frequency", unit="Hz", positive=True),
    # A phase is signed (U_B ahead of or behind U_L): linear scale.
    "ellipse_phase_deg": ParameterLabel(symbol="ellipse phase", unit="deg", positive=False),
}

# Longest suffix first: "_m_s" before "_s".
_SUFFIX_UNITS = (
    ("_m_s", "m/s"),
    ("_n_s", "N/s"),
    ("_hz", "Hz"),
    ("_deg", "deg"),
    ("_n", "N"),
    ("_s", "s"),
    ("_v", "V"),
)


def parameter_label(name: str) -> ParameterLabel:
    """The label of ``name``: from :data:`STIMULUS_LABELS`, else from its unit suffix."""
    if name in STIMULUS_LABELS:
        return STIMULUS_LABELS[name]
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            return ParameterLabel(symbol=name[: -len(suffix)], unit=unit, positive=False)
    return ParameterLabel(symbol=name, unit="", positive=False)
