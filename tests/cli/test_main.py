"""The psychoclick command line: one table of commands, light parsing, exit codes, README."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from support import HANG_S

from psychoclick.cli import main as cli
from psychoclick.errors import ParameterError

ROOT = Path(__file__).resolve().parents[2]
NAMES = [c.name for c in cli.COMMANDS]

#: what ``--help`` must never import (the brief's list, and the other dependencies too)
HEAVY = ("numba", "scipy", "pandas", "pyarrow", "rerun", "matplotlib", "statsmodels",
         "numpy", "pydantic", "yaml", "rich")

# Runs ``python -m psychoclick ARGS`` in this process and then prints, on the last line, the
# exit code and every module imported, so the check sees exactly what the command imported.
PROBE = """
import json, runpy, sys
args = json.loads(sys.argv[1])
sys.argv = ["psychoclick", *args]
code = None
try:
    runpy.run_module("psychoclick", run_name="__main__", alter_sys=True)
except SystemExit as exc:
    code = exc.code
print("\\n" + json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _probe(args: list[str]) -> tuple[int, str, list[str]]:
    out = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args)], capture_output=True,
                         text=True, cwd=ROOT, timeout=HANG_S)
    assert out.returncode == 0, out.stderr
    text, _, last = out.stdout.rstrip("\n").rpartition("\n")
    result = json.loads(last)
    return result["code"], text, result["modules"]


def _heavy(modules: list[str]) -> list[str]:
    return sorted(m for m in modules if m.split(".")[0] in HEAVY)


def test_bare_help_lists_every_command_and_imports_no_command():
    code, text, modules = _probe(["--help"])
    assert code == 0
    listed = re.findall(r"^    (\w+)", text, flags=re.M)
    assert listed == NAMES
    for c in cli.COMMANDS:
        # argparse wraps the help; compare the words
        assert " ".join(c.help.split()[:4]) in " ".join(text.split()), c.name
    assert _heavy(modules) == []
    assert [m for m in modules if m.startswith("psychoclick.cli.")] == ["psychoclick.cli.main"]


def test_bare_help_ends_with_examples_of_commands_that_exist():
    code, text, _ = _probe(["--help"])
    assert code == 0
    assert " ".join(text.split()).endswith(" ".join(cli.EXAMPLES.split()))
    lines = cli.EXAMPLES.splitlines()
    assert lines[0] == "examples:" and 1 <= len(lines) - 1 <= 2
    for line in lines[1:]:
        words = line.split()
        assert words[0] == "psychoclick" and words[1] in NAMES, line
        cli.command_parser(words[1]).parse_args(words[2:])


#: commands whose examples take a second or two and need nothing but the repository
CHEAP = ("validate", "init")


def test_the_cheap_examples_run(tmp_path, monkeypatch, capsys):
    """Every example of a cheap command, in --help (the top level's too), runs and
    succeeds: from the repository (its protocols/) or an empty directory (init's files)."""
    lines = cli.EXAMPLES.splitlines()[1:] + [line for name in CHEAP
                                             for line in cli.load(name).EXAMPLES.splitlines()[1:]]
    ran = []
    for k, line in enumerate(lines):
        argv = line.split()[1:]
        if argv[0] not in CHEAP:
            continue
        here = ROOT if argv[0] == "validate" else tmp_path / str(k)
        here.mkdir(exist_ok=True)
        monkeypatch.chdir(here)
        assert cli.main(argv) == 0, (line, capsys.readouterr().err)
        ran.append(argv[0])
    assert set(ran) == set(CHEAP)


@pytest.mark.parametrize("name", NAMES)
def test_command_help_imports_only_its_module(name):
    code, text, modules = _probe([name, "--help"])
    assert code == 0
    assert text.startswith(f"usage: psychoclick {name}")
    assert _heavy(modules) == []
    ours = {m for m in modules if m.startswith("psychoclick")}
    assert ours <= {"psychoclick", "psychoclick.errors", "psychoclick.cli",
                    "psychoclick.cli.main", "psychoclick.cli.arguments", f"psychoclick.cli.{name}"}
    assert f"psychoclick.cli.{name}" in ours
    # the help ends with the command's examples
    module = cli.load(name)
    assert " ".join(text.split()).endswith(" ".join(module.EXAMPLES.split()))


@pytest.mark.parametrize("name", NAMES)
def test_command_module_contract(name):
    c = cli.command(name)
    assert c.module == f"psychoclick.cli.{name}"
    module = cli.load(name)
    assert module.HELP == c.help  # the table repeats it so that --help imports no module
    assert "\n" not in module.HELP
    assert callable(module.add_arguments) and callable(module.run)
    lines = module.EXAMPLES.splitlines()
    assert lines[0] == "examples:" and 1 <= len(lines) - 1 <= 2
    parser = cli.command_parser(name)
    for line in lines[1:]:
        words = line.split()
        assert words[:2] == ["psychoclick", name], line
        parser.parse_args(words[2:])  # every example is a valid command line


@pytest.mark.parametrize("name", NAMES)
def test_every_option_says_its_default(name):
    parser = cli.command_parser(name)
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{name} {action.dest}: no help"
        if action.option_strings:
            text = parser._get_formatter()._expand_help(action)  # %(default)s filled in
            assert "default" in text or action.required, f"{name} {action.option_strings}"


def _readme_rows() -> dict[str, str]:
    """The ## Commands table of the README: command name -> its first cell."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## Commands\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| `psychoclick (\w+)(.*?)` \|", line)
        if m:
            rows[m.group(1)] = m.group(2)
    return rows


def _long_options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings
            if s.startswith("--") and s != "--help"}


def test_readme_table_names_exactly_the_commands_in_order():
    assert list(_readme_rows()) == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_readme_row_shows_exactly_the_options(name):
    row = _readme_rows()[name]
    shown = set(re.findall(r"--[a-z][a-z0-9-]*", row))
    assert shown == _long_options(cli.command_parser(name))


def test_exit_codes(monkeypatch, capsys, tmp_path):
    from psychoclick import __version__
    from psychoclick.cli import validate

    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"psychoclick {__version__}"
    assert cli.main([]) == 2
    assert cli.main(["nope"]) == 2
    assert cli.main(["replicate", "p.yaml", "--replicates", "0", "--out", "x"]) == 2
    assert cli.main(["report"]) == 2
    capsys.readouterr()

    def invalid(args):
        raise ParameterError("'f2_n' must be greater than 'f1_n' (got f1_n=0.7, f2_n=0.4)")

    monkeypatch.setattr(validate, "run", invalid)
    assert cli.main(["validate", "x.yaml"]) == 1
    assert capsys.readouterr().err == ("psychoclick validate: error: 'f2_n' must be greater "
                                       "than 'f1_n' (got f1_n=0.7, f2_n=0.4)\n")

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(validate, "run", interrupted)
    assert cli.main(["validate", "x.yaml"]) == 130
    assert capsys.readouterr().err == "psychoclick validate: interrupted\n"


def test_python_m_psychoclick_is_the_command():
    out = subprocess.run([sys.executable, "-m", "psychoclick", "validate",
                          "protocols/paper.yaml"], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and "valid" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "psychoclick", "validate", "nope.yaml"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr


def test_report_options_before_or_after_the_sessions(tmp_path, capsys):
    from analysis.synthetic import session_rows, write_session

    session = write_session(tmp_path / "s", session_rows(participants=["P01", "P02"], seed=1))
    for argv in (["--out", str(tmp_path / "a"), str(session)],
                 [str(session), "--out", str(tmp_path / "b")]):
        assert cli.main(["report", *argv, "--format", "md", "--bootstrap", "20"]) == 0
    assert (tmp_path / "a" / "report.md").is_file() and (tmp_path / "b" / "report.md").is_file()


def test_light_copies_of_choices_agree_with_the_model():
    """Parsers keep their choices as literals (importing the model would load numpy)."""
    from psychoclick.cli import control, press
    from psychoclick.device.trial_spec import PAPER_CONDITIONS
    from psychoclick.physics.loop import FIDELITIES

    assert press.CONDITIONS == tuple(sorted(PAPER_CONDITIONS))
    assert control.FIDELITIES == FIDELITIES
