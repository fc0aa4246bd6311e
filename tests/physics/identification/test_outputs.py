"""The files of an identification (identified.yaml, identification.json, figures)."""

import json
import math
import subprocess
import sys

from physics.identification.support import PAPER

from psychoclick.physics.identification import (
    JSON_FILE,
    PLATE_FILE,
    UNRELIABLE_PLATE_FILE,
    IdentificationSettings,
    SimulatedInstrument,
    SweepSettings,
    figure_file,
    identify,
    write_outputs,
)


def test_noisy_unreliable_result_writes_strict_json_and_no_plate_under_the_trusted_name(tmp_path):
    settings = IdentificationSettings(sweep=SweepSettings(noise_m_s=0.3), bootstrap_samples=50)
    result = identify(SimulatedInstrument(PAPER), settings, seed=0)
    assert not result.reliable
    (tmp_path / PLATE_FILE).write_text("stale")
    paths = write_outputs(result, tmp_path)
    assert not (tmp_path / PLATE_FILE).exists()
    assert paths["json"] == tmp_path / JSON_FILE
    doc = json.loads(paths["json"].read_text(), parse_constant=lambda c: math.nan)
    assert doc["reliable"] is False and doc["measured_plate"] == "paper default"
    # strict JSON: NaN/inf written as null, never as the non-standard NaN/Infinity
    assert "NaN" not in paths["json"].read_text() and "Infinity" not in paths["json"].read_text()
    for m in result.modes:
        assert paths[m.name] == tmp_path / figure_file(m.name)
        assert paths[m.name].name == f"identification_{m.name}.png"
    if "plate" in paths:
        assert paths["plate"] == tmp_path / UNRELIABLE_PLATE_FILE


def test_importing_the_package_does_not_import_matplotlib():
    code = "import sys, psychoclick.physics.identification; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"
