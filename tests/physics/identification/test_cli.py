"""``psychoclick identify`` (psychoclick.cli.identify) on the identification package.

(Here rather than under tests/cli/ because this package is what the command drives.)
"""

import argparse
import json
import subprocess
import sys

import pytest
from physics.identification.support import one_percent_noise, perturbed_plate

from psychoclick.cli import identify as cli
from psychoclick.errors import IdentificationError
from psychoclick.physics import identification, loop
from psychoclick.physics.identification import PLATE_FILE, UNRELIABLE_PLATE_FILE
from psychoclick.physics.plate import load_plate, save_plate


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser


def parse(argv):
    return build_parser().parse_args(argv)


def test_cli_writes_a_plate_file_the_controller_tunes_from(tmp_path):
    true_plate = perturbed_plate(4)
    plate_path = save_plate(true_plate, tmp_path / "true.yaml")
    out = tmp_path / "id"
    args = parse(["--out", str(out), "--plate", str(plate_path), "--seed", "3",
                  "--noise-m-s", str(one_percent_noise(true_plate))])
    assert cli.run(args) == 0
    identified = load_plate(out / PLATE_FILE)
    for got, true in zip(identified.modes, true_plate.modes, strict=True):
        assert abs(got.resonance_hz - true.resonance_hz) <= 5.0
        assert got.bandwidth_rad_s == pytest.approx(true.bandwidth_rad_s, rel=0.02)
        assert got.gain_m_s_per_v == pytest.approx(true.gain_m_s_per_v, rel=0.02)
    doc = json.loads((out / "identification.json").read_text())
    assert doc["reliable"] is True and doc["reasons"] == [] and doc["seed"] == 3
    assert doc["plate_file"] == PLATE_FILE
    assert doc["command"] == "identify" and doc["measured_plate"] == str(plate_path)
    bend = doc["modes"]["bending"]
    assert set(bend) >= {"estimates", "uncertainties", "residuals", "sweep", "reliable", "reasons"}
    assert len(bend["sweep"]["frequency_hz"]) == len(bend["residuals"]["model_d_m_s"])
    for name in ("bending", "longitudinal"):
        assert (out / f"identification_{name}.png").stat().st_size > 10_000
    assert not (out / UNRELIABLE_PLATE_FILE).exists()


def test_cli_unreliable_run_writes_no_identified_yaml(tmp_path):
    out = tmp_path / "id"
    out.mkdir()
    (out / PLATE_FILE).write_text("stale")  # left by an earlier run
    args = parse(["--out", str(out), "--from-hz", "34300"])
    assert cli.settings_from_args(args).max_extension_hz == 0  # a given range is not widened
    with pytest.raises(IdentificationError, match="unreliable"):
        cli.run(args)
    assert not (out / PLATE_FILE).exists()
    assert (out / UNRELIABLE_PLATE_FILE).exists()
    doc = json.loads((out / "identification.json").read_text())
    assert doc["reliable"] is False and doc["plate_file"] == UNRELIABLE_PLATE_FILE
    assert any(r.startswith("bending: the sweep does not reach below") for r in doc["reasons"])


def test_cli_default_settings_are_the_packages_and_widen_the_sweep():
    settings = cli.settings_from_args(parse(["--out", "unused"]))
    assert settings == identification.IdentificationSettings(
        sweep=identification.SweepSettings(noise_m_s=identification.DEFAULT_NOISE_M_S))
    assert settings.max_extension_hz > 0


def test_cli_defaults_written_out_match_the_package():
    # cli.identify writes them out so that --help imports no numpy (see its comment)
    assert cli.DEFAULT_FROM_HZ == identification.DEFAULT_FROM_HZ
    assert cli.DEFAULT_TO_HZ == identification.DEFAULT_TO_HZ
    assert cli.DEFAULT_VOLTAGE_V == identification.DEFAULT_VOLTAGE_V
    assert cli.DEFAULT_NOISE_M_S == identification.DEFAULT_NOISE_M_S
    assert cli.FIDELITIES == loop.FIDELITIES


def test_cli_module_follows_the_command_contract():
    assert isinstance(cli.HELP, str) and "\n" not in cli.HELP
    assert cli.EXAMPLES.startswith("examples:\n")
    for line in cli.EXAMPLES.splitlines()[1:]:
        words = line.split()
        assert words[:2] == ["psychoclick", "identify"]
        parse(words[2:])  # every example parses
    for action in build_parser()._actions:
        if action.dest != "help":  # a required option has no default and says so
            assert ("required" if action.required else "default") in action.help, action.dest


def test_cli_module_imports_only_the_standard_library_and_errors():
    code = ("import sys, psychoclick.cli.identify; "
            "print(sorted(m for m in sys.modules if m.startswith('psychoclick')"
            " or m.split('.')[0] in ('numpy', 'scipy', 'matplotlib', 'yaml', 'pydantic')))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout
    assert eval(loaded) == ["psychoclick", "psychoclick.cli", "psychoclick.cli.identify",
                            "psychoclick.errors"]
