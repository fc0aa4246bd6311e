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


# Column and parameter names as trials.csv spells them: a reader of the report sees labels
# with units ("U_B (m/s)") instead (issue 24 item 6).
RAW_NAMES = (*STIMULUS_LABELS, "stimulus_level", "stimulus_parameter", "rt_s", "response_key")


def _parametric_session(directory):
    import numpy as np
    import pandas as pd
    from scipy import special

    rng = np.random.default_rng(5)
    rows = []
    for participant in ("P01", "P02", "P03"):
        index = 0
        for _ in range(10):
            for level in (0.05, 0.1, 0.15, 0.2, 0.3):
                p_yes = 0.03 + 0.95 * special.ndtr((np.log(level) - np.log(0.12)) / 0.4)
                rows.append((participant, index, f"C1@{level:g}", False, "u_b_m_s", level, p_yes))
                index += 1
            rows.append((participant, index, "C0", True, "", np.nan, 0.03))
            index += 1
    columns = ["participant", "trial_index", "condition", "is_catch", "stimulus_parameter",
               "stimulus_level", "p"]
    frame = pd.DataFrame(rows, columns=columns)
    frame["response"] = np.where(rng.random(len(frame)) < frame.pop("p"), "yes", "no")
    directory.mkdir()
    frame.to_csv(directory / "trials.csv", index=False)
    (directory / "protocol.yaml").write_text(
        "name: levels\nseed: 1\nconditions:\n  C1: {}\n  C0: {catch: true}\n", encoding="utf-8"
    )
    return directory


def _raw_names_in(path) -> list[str]:
    # The HTML embeds the figures as SVG, whose text matplotlib writes as comments: the
    # axis labels are scanned too.
    text = path.read_text(encoding="utf-8")
    return [name for name in RAW_NAMES if name in text]


def test_the_rendered_reports_name_no_raw_parameter(tmp_path, adaptive_session) -> None:
    from analysis.report import report

    parametric = report([_parametric_session(tmp_path / "levels")], bootstrap=20)
    adaptive = report([adaptive_session], out=tmp_path / "adaptive", bootstrap=20)
    for result in (parametric, adaptive):
        for name in ("report.md", "report.html"):
            assert _raw_names_in(result.files[name]) == [], (result.out_dir, name)
    page = parametric.files["report.html"].read_text(encoding="utf-8")
    assert "U_B (m/s)" in page and "Threshold (m/s)" in page
    page = adaptive.files["report.html"].read_text(encoding="utf-8")
    assert "U_B (m/s)" in page and "Threshold (m/s)" in page
