"""psychoclick init: a commented protocol for a new study, valid as written, never over an
existing file unless --force (issue 18)."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from psychoclick.cli import init
from psychoclick.cli import main as cli
from psychoclick.experiment.protocol import load_protocol, validate_file
from psychoclick.experiment.schema import PARAMETER_BOUNDS, RESPONSE_TIME, VOLTAGE_LIMIT
from psychoclick.physics.controller import ControllerSettings

ROOT = Path(__file__).resolve().parents[2]
#: the paper's PI as published: no decoupling, no load compensation (paper section 3)
PUBLISHED = ControllerSettings(decoupling=False, load_compensation=False)
PAPER = ROOT / "protocols" / "paper.yaml"

#: each bounded field and the range its comment must state
BOUNDS = {**{k: b.describe() for k, b in PARAMETER_BOUNDS.items()},
          "response_time_s": RESPONSE_TIME.describe(), "voltage_limit_v": VOLTAGE_LIMIT.describe()}


@pytest.mark.parametrize("design", init.DESIGNS)
def test_each_design_writes_a_protocol_that_validates(design, tmp_path, capsys):
    out = tmp_path / f"{design}.yaml"
    assert cli.main(["init", "study_1", "--design", design, "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    loaded, errors, warnings = validate_file(out)
    assert errors == [] and warnings == [] and loaded.name == "study_1"
    assert cli.main(["validate", str(out)]) == 0
    text = out.read_text()
    assert "THIS_FILE" not in text and f"psychoclick validate {out}" in text
    assert yaml.safe_load(text)["name"] == "study_1"


@pytest.mark.parametrize("design", init.DESIGNS)
def test_every_field_is_commented_with_its_range_and_unit(design):
    lines = init.template(design).splitlines()
    fields = [(m.group(1), line) for line in lines
              if (m := re.match(r"^\s*([a-z_0-9]+):\s*[^\s#{][^#]*#", line + "#"))]
    assert fields
    for name, line in fields:
        if name in BOUNDS:
            assert BOUNDS[name] in line, f"{design}: {name} does not say {BOUNDS[name]!r}"
    # a scalar field without a comment: only where the line above explains it
    bare = [line for line in lines if re.match(r"^\s*[a-z_0-9]+: [^{\[>#]", line) and "#" not in line]
    assert all(f.strip().startswith(("method:", "max_value:", "source:")) for f in bare), bare
    assert len(init.NAME_LINE.findall(init.template(design))) == 1


def test_the_paper_design_is_protocols_paper_yaml_with_the_published_controller(tmp_path):
    """Compared with protocols/paper.yaml as it is now (it may change): the same trials,
    design, participants and reference; the controller is the paper's PI as published."""
    out = tmp_path / "mine.yaml"
    assert cli.main(["init", "mine", "--out", str(out)]) == 0
    mine, paper = load_protocol(out), load_protocol(PAPER)
    assert mine.name == "mine"
    # the trials are the same but for the controller's two options, compared below
    assert {c: replace(t, controller=PUBLISHED) for c, t in mine.conditions.items()} == \
        {c: replace(t, controller=PUBLISHED) for c, t in paper.conditions.items()}
    assert {t.controller for t in mine.conditions.values()} == \
        {replace(t.controller, decoupling=False, load_compensation=False)
         for t in paper.conditions.values()}
    assert mine.design == paper.design and mine.population == paper.population
    assert mine.participant_ids == paper.participant_ids and mine.model.seed == paper.model.seed
    assert mine.reference == paper.reference
    assert (mine.plate, mine.finger) == (paper.plate, paper.finger)
    controller = mine.model.device.controller
    assert controller.decoupling is False and controller.load_compensation is False
    ignore = {"decoupling", "load_compensation"}
    assert controller.model_dump(exclude=ignore) == \
        paper.model.device.controller.model_dump(exclude=ignore)
    assert mine.model.device.model_dump(exclude={"controller"}) == \
        paper.model.device.model_dump(exclude={"controller"})


def test_refuses_to_overwrite_unless_forced(tmp_path, capsys):
    out = tmp_path / "s.yaml"
    out.write_text("keep me\n")
    assert cli.main(["init", "s", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err == f"psychoclick init: error: --out {out}: exists; give --force to overwrite it\n"
    assert out.read_text() == "keep me\n"
    assert cli.main(["init", "s", "--out", str(out), "--force"]) == 0
    assert validate_file(out)[1] == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]  # no temporary left
    assert cli.main(["init", "s", "--out", str(tmp_path)]) == 1
    assert "is a directory" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["my study", "../up", "-x", "a" * 33, "p.yaml", "é"])
def test_the_name_must_be_an_identifier(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", name]) in (1, 2)  # "-x" reads as an option: a usage error
    err = capsys.readouterr().err.strip().splitlines()
    if name != "-x":
        assert len(err) == 1 and "NAME (the protocol name) must be 1 to 32 letters" in err[0]
        assert repr(name) in err[0]
    assert list(tmp_path.iterdir()) == []


def test_default_file_is_name_yaml_here_and_parents_are_made(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", "pilot"]) == 0
    assert load_protocol(tmp_path / "pilot.yaml").name == "pilot"
    deep = tmp_path / "studies" / "2027" / "a.yaml"
    assert cli.main(["init", "a", "--design", "staircase", "--out", str(deep)]) == 0
    assert load_protocol(deep).adaptive is not None


def test_the_templates_are_package_data():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"experiment/templates/*.yaml"' in text
    assert sorted(p.stem for p in init.TEMPLATE_DIR.glob("*.yaml")) == sorted(init.DESIGNS)
