"""Plate parameters and the plate file (issue 2, section 2)."""

import math

import pytest
import yaml

from psychoclick.errors import ParameterError, PlateFileError
from psychoclick.physics.plate import ModeParameters, PlateParameters, load_plate, save_plate


def test_paper_identification_derived_numbers():
    p = PlateParameters()
    # paper-notes section 2: G = 0.0467 / 0.0400 m/s/V, tau = 4.55 / 5.31 ms
    assert p.bending.gain_m_s_per_v == pytest.approx(0.04667, rel=1e-3)
    assert p.longitudinal.gain_m_s_per_v == pytest.approx(0.04, rel=1e-9)
    assert p.bending.tau_s == pytest.approx(4.545e-3, rel=1e-3)
    assert p.longitudinal.tau_s == pytest.approx(5.305e-3, rel=1e-3)
    assert p.bending.detuning_rad_s(34_200) == pytest.approx(628.3, rel=1e-3)
    assert p.longitudinal.detuning_rad_s(34_200) == pytest.approx(-314.2, rel=1e-3)


def test_plate_file_has_exactly_the_documented_shape(tmp_path):
    path = save_plate(PlateParameters(), tmp_path / "plate.yaml")
    data = yaml.safe_load(path.read_text())
    assert set(data) == {"bending", "longitudinal"}
    assert data["bending"]["resonance_hz"] == 34100
    assert load_plate(path) == PlateParameters()


def test_plate_file_in_the_issue_text_loads(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("bending:      {resonance_hz: 34100, bandwidth_rad_s: 440, gain_m_s_per_v: 0.04667}\n"
                 "longitudinal: {resonance_hz: 34250, bandwidth_rad_s: 377, gain_m_s_per_v: 0.04}\n")
    p = load_plate(f)
    assert p.bending.resonance_hz == 34100 and p.longitudinal.gain_m_s_per_v == 0.04


@pytest.mark.parametrize("text, words", [
    ("bending: {resonance_hz: 34100}\n", "missing"),
    ("bending: {resonance_hz: 34100, bandwidth_rad_s: 440, gain_m_s_per_v: 0.04}\n", "longitudinal"),
    ("bending: {resonance_hz: -1, bandwidth_rad_s: 440, gain_m_s_per_v: 0.04}\n"
     "longitudinal: {resonance_hz: 34250, bandwidth_rad_s: 377, gain_m_s_per_v: 0.04}\n", "resonance_hz"),
    ("bending: {resonance_hz: 34100, bandwidth_rad_s: 440, gain: 0.04}\n"
     "longitudinal: {resonance_hz: 34250, bandwidth_rad_s: 377, gain_m_s_per_v: 0.04}\n", "gain"),
    ("[1, 2\n", "YAML"),
])
def test_bad_plate_files_name_file_and_field(tmp_path, text, words):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(PlateFileError) as err:
        load_plate(f)
    assert str(f) in str(err.value) and words in str(err.value)


def test_mode_validation_message_shape():
    with pytest.raises(ParameterError, match=r"'bandwidth_rad_s' must be a positive finite number \(got bandwidth_rad_s=0"):
        ModeParameters(resonance_hz=34e3, bandwidth_rad_s=0.0, gain_m_s_per_v=0.04)


def test_steady_velocity_is_on_the_circle_of_eq_11():
    m = PlateParameters().bending
    for f in (34_000, 34_100, 34_200, 34_480):
        u = m.steady_velocity(60.0, f)
        r = m.gain_m_s_per_v * 60 / 2
        assert math.hypot(u.real - r, u.imag) == pytest.approx(r, rel=1e-12)
