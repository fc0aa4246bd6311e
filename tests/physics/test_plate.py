"""Plate parameters and the plate file (issue 2, section 2)."""

import math
import os
import re

import pytest
import yaml

from psychoclick.errors import ParameterError, PlateFileError
from psychoclick.physics.plate import (
    ModeParameters,
    PlateParameters,
    load_plate,
    plate_from_dict,
    save_plate,
)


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


# --- the plate file: bounded and finite (issue 13) ---

_MODE = {"resonance_hz": 34100, "bandwidth_rad_s": 440, "gain_m_s_per_v": 0.04}


@pytest.mark.parametrize("value, words", [
    (float("nan"), "must be a finite number (got resonance_hz=nan)"),
    (float("inf"), "must be a finite number (got resonance_hz=inf)"),
    (10**400, "must be a finite number"),
    (True, "must be a number (got resonance_hz=True)"),
    ("34100", "must be a number (got resonance_hz='34100')"),
    ([34100], "must be a number"),
])
def test_every_plate_number_is_a_finite_number(value, words):
    data = {"bending": {**_MODE, "resonance_hz": value}, "longitudinal": dict(_MODE)}
    with pytest.raises(PlateFileError, match=re.escape(words)) as err:
        plate_from_dict(data, source="p.yaml")
    assert str(err.value).startswith("p.yaml: 'bending': ") and "\n" not in str(err.value)


def test_mixed_keys_are_named_not_a_traceback():
    with pytest.raises(PlateFileError, match=r"unknown key\(s\) \['x', 1\]"):
        plate_from_dict({"bending": dict(_MODE), "longitudinal": dict(_MODE), 1: 2, "x": 3})
    with pytest.raises(PlateFileError, match=r"has unknown key\(s\) \['q', 2\]"):
        plate_from_dict({"bending": {**_MODE, 2: 1, "q": 1}, "longitudinal": dict(_MODE)})


@pytest.mark.parametrize("content, words", [
    (b"\x89PNG\r\n\x1a\n\xff", "not UTF-8"),
    ("bending: {resonance_hz: 1}\n1: 2\n", "a key must be text"),
    ("bending: {}\nbending: {}\n", "duplicate key 'bending' (first at line 1, again at line 2)"),
])
def test_a_hostile_plate_file_is_one_line(tmp_path, content, words):
    f = tmp_path / "plate.yaml"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(PlateFileError, match=re.escape(words)) as err:
        load_plate(f)
    assert str(f) in str(err.value) and "\n" not in str(err.value)


def test_a_fifo_is_not_read(tmp_path):
    fifo = tmp_path / "plate.yaml"
    os.mkfifo(fifo)
    with pytest.raises(PlateFileError, match="not a regular file"):
        load_plate(fifo)
