"""Hostile-but-fair command lines (issue 13, items 7 and 8): every bad flag value and every
bad output path ends in one line and exit 1 (invalid input) or argparse's usage block and
exit 2, never a traceback, and writes nothing.

Each case runs ``python -m psychoclick ...`` in a subprocess from an empty directory of
tmp_path, so a relative write would land there; the whole of tmp_path must be byte for byte
what it was before the command. Every case fails before any simulation, so each takes the
import time of its command and no more.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from support import FUZZ, HANG_S

from psychoclick.cli import arguments
from psychoclick.errors import OutputPathError
from psychoclick.outputs import check_out_dir, inside, make_out_dir, output_files

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = str(ROOT / "protocols" / "paper.yaml")

BINARY = b"\x00\x01\xff\xfe\x89PNG\r\n"


@dataclass(frozen=True)
class Case:
    """``argv(tmp)`` after ``psychoclick``; the exit code and a fragment of the error line
    expected; ``setup(tmp)`` writes the inputs (or the traps in --out) first."""

    id: str
    argv: Callable[[Path], list[str]]
    code: int
    says: str
    setup: Callable[[Path], None] = lambda tmp: None


def _write(name: str, content: bytes | str) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        data = content.encode() if isinstance(content, str) else content
        (tmp / name).write_bytes(data)

    return setup


def _out_with_link(name: str) -> Callable[[Path], None]:
    """--out exists and holds ``name``, a symbolic link to a file outside it."""

    def setup(tmp: Path) -> None:
        (tmp / "outside.txt").write_text("not yours\n")
        (tmp / "out").mkdir()
        (tmp / "out" / name).symlink_to(tmp / "outside.txt")

    return setup


def _out_with_dir(name: str) -> Callable[[Path], None]:
    def setup(tmp: Path) -> None:
        (tmp / "out" / name).mkdir(parents=True)

    return setup


def command(name: str, *extra: str) -> Callable[[Path], list[str]]:
    """``name`` with what it requires (replicate: the paper's protocol, 2 replications),
    then ``extra`` (a repeated option: argparse keeps the last), then --out tmp/out."""
    head = [name, PROTOCOL, "--replicates", "2"] if name == "replicate" else [name]
    return lambda tmp: [*head, *extra, "--out", str(tmp / "out")]


def replicate(*extra: str) -> Callable[[Path], list[str]]:
    return command("replicate", *extra)


def with_file(name: str, flag: str, file: str, *extra: str) -> Callable[[Path], list[str]]:
    return lambda tmp: [name, flag, str(tmp / file), *extra, "--out", str(tmp / "out")]


USAGE, INVALID = 2, 1

CASES = [
    # seeds: integers in [0, 2**63)
    Case("replicate-seed-negative", replicate("--seed", "-1"), USAGE, "argument --seed: must be"),
    Case("replicate-seed-2**63", replicate("--seed", str(2**63)), USAGE, "[0, 2**63)"),
    Case("press-seed-negative", command("press", "--seed", "-1"), USAGE,
         "argument --seed: must be an integer in [0, 2**63) (got -1)"),
    Case("press-seed-not-integer", command("press", "--seed", "1.5"), USAGE,
         "invalid seed value: '1.5'"),
    Case("identify-seed-negative", command("identify", "--seed", "-3"), USAGE,
         "argument --seed: must be an integer in [0, 2**63) (got -3)"),
    Case("calibrate-seed-2**64", command("calibrate", "--seed", str(2**64)), USAGE,
         "argument --seed: must be an integer in [0, 2**63)"),
    # --set values
    Case("replicate-set-unclosed-yaml", replicate("--set", "description=[unclosed"), INVALID,
         "--set 'description=[unclosed': the value is not valid YAML: expected ',' or ']'"),
    Case("replicate-set-python-tag", replicate("--set", "description=!!python/object:os.system x"),
         INVALID, "not valid YAML: could not determine a constructor"),
    Case("replicate-set-no-field", replicate("--set", "=3"), INVALID, "expected FIELD.PATH=VALUE"),
    # float flags: finite, within their physical range
    Case("press-peak-force-inf", command("press", "--peak-force-n", "inf"), USAGE,
         "argument --peak-force-n: must be a finite number (got inf)"),
    Case("press-peak-force-nan", command("press", "--peak-force-n", "nan"), USAGE,
         "must be a finite number (got nan)"),
    Case("press-peak-force-negative", command("press", "--peak-force-n", "-1"), USAGE,
         "must be in (0, 10]"),
    Case("press-peak-force-beyond-sensor", command("press", "--peak-force-n", "50"), USAGE,
         "must be in (0, 10]"),
    Case("press-f1-nan", command("press", "--f1-n", "NaN"), USAGE,
         "argument --f1-n: must be a finite number (got NaN)"),
    Case("press-f1-zero", command("press", "--f1-n", "0"), USAGE,
         "argument --f1-n: must be in (0, 10] (got 0)"),
    # "--f2-n -inf" would be refused as "expected one argument" (argparse reads -inf as an
    # option): the = form reaches the type
    Case("press-f2-minus-inf", command("press", "--f2-n=-inf"), USAGE,
         "argument --f2-n: must be a finite number (got -inf)"),
    Case("press-u-nan", command("press", "--u-m-s", "nan"), USAGE,
         "argument --u-m-s: must be a finite number"),
    Case("press-u-negative", command("press", "--u-m-s", "-0.1"), USAGE, "must be in [0, 2]"),
    Case("press-u-beyond-drive", command("press", "--u-m-s", "5"), USAGE, "must be in [0, 2]"),
    Case("press-f2-below-f1", command("press", "--f1-n", "0.5", "--f2-n", "0.45"), INVALID,
         "'f2_n' must be greater than 'f1_n'"),
    Case("press-f1-below-release", command("press", "--f1-n", "0.1"), INVALID, "'release_n'"),
    Case("identify-noise-nan", command("identify", "--noise-m-s", "nan"), USAGE,
         "argument --noise-m-s: must be a finite number"),
    Case("identify-noise-negative", command("identify", "--noise-m-s", "-0.01"), USAGE,
         "must be in [0, 1]"),
    Case("identify-voltage-inf", command("identify", "--voltage-v", "inf"), USAGE,
         "argument --voltage-v: must be a finite number"),
    Case("identify-voltage-beyond-drive", command("identify", "--voltage-v", "200"), USAGE,
         "must be in (0, 150]"),
    Case("identify-voltage-zero", command("identify", "--voltage-v", "0"), USAGE,
         "must be in (0, 150]"),
    Case("identify-from-nan", command("identify", "--from-hz", "nan"), USAGE,
         "argument --from-hz: must be a finite number"),
    Case("identify-to-gigahertz", command("identify", "--to-hz", "1e9"), USAGE,
         "argument --to-hz: must be in [1000, 200000]"),
    Case("identify-empty-range", command("identify", "--from-hz", "40000"), INVALID,
         "'to_hz' must be greater than 'from_hz'"),
    # counts, bounded
    Case("calibrate-check-zero-replicates", command("calibrate", "--check", "--replicates", "0"),
         USAGE, "argument --replicates: must be in [1, 100000]"),
    Case("calibrate-too-many-replicates", command("calibrate", "--replicates", "100001"), USAGE,
         "argument --replicates: must be in [1, 100000] (got 100001)"),
    Case("calibrate-too-many-workers", command("calibrate", "--workers", "65"), USAGE,
         "argument --workers: must be in [1, 64]"),
    Case("replicate-too-many-replicates", replicate("--replicates", "1000000"), USAGE,
         "argument --replicates: must be in [1, 100000]"),
    Case("replicate-zero-workers", replicate("--workers", "0"), USAGE,
         "argument --workers: must be in [1, 64] (got 0)"),
    Case("replicate-too-many-workers", replicate("--workers", "65"), USAGE, "[1, 64]"),
    Case("replicate-too-many-participants", replicate("--participants", "1001"), USAGE,
         "argument --participants: must be in [2, 1000]"),
    Case("replicate-one-participant", replicate("--participants", "1"), USAGE,
         "argument --participants: must be in [2, 1000] (got 1)"),
    Case("replicate-too-many-sessions", replicate("--replicates", "100000", "--participants", "1000"),
         INVALID, "'replicates' x 'participants' must be at most 1000000"),
    # the calibrate target table
    Case("calibrate-target-binary", with_file("calibrate", "--target", "t.yaml"), INVALID,
         "t.yaml: not a target table (not UTF-8 text", _write("t.yaml", BINARY)),
    Case("calibrate-target-mixed-keys", with_file("calibrate", "--target", "t.yaml"), INVALID,
         "(got condition 5)", _write("t.yaml", "C1: {median: 90}\n5: {std: 2}\n")),
    Case("calibrate-target-unknown-condition", with_file("calibrate", "--target", "t.yaml"),
         INVALID, "(got condition 'C9')", _write("t.yaml", "C9: {median: 90}\n")),
    Case("calibrate-target-mixed-statistics", with_file("calibrate", "--target", "t.yaml"),
         INVALID, "'q50' is not one of", _write("t.yaml", "C1: {median: 90, q50: 3}\n")),
    Case("calibrate-target-not-a-rate", with_file("calibrate", "--target", "t.yaml"), INVALID,
         "'C1.std' must be a success rate in [0, 100] % (got 'abc')",
         _write("t.yaml", "C1: {std: abc}\n")),
    Case("calibrate-target-nan", with_file("calibrate", "--target", "t.yaml"), INVALID,
         "'C1.median' must be a success rate", _write("t.yaml", "C1: {median: .nan}\n")),
    Case("calibrate-target-bad-yaml", with_file("calibrate", "--target", "t.yaml"), INVALID,
         "t.yaml:2: not valid YAML", _write("t.yaml", "C1: {median: [3\n")),
    Case("calibrate-target-missing", with_file("calibrate", "--target", "nope.yaml"), INVALID,
         "nope.yaml: cannot read the target table"),
    # plate files (the loader is physics/plate.py; the command must say it in one line)
    Case("control-plate-binary", with_file("control", "--plate", "p.yaml"), INVALID, "p.yaml",
         _write("p.yaml", BINARY)),
    Case("control-plate-mixed-keys", with_file("control", "--plate", "p.yaml"), INVALID,
         "p.yaml", _write("p.yaml", "bending: {resonance_hz: 34100}\n5: 2\n")),
    # --out: an existing file, or a file under one
    *(Case(f"{name}-out-is-a-file", command(name), INVALID, "exists and is not a directory",
           _write("out", "a file\n"))
      for name in ("replicate", "press", "calibrate", "control", "identify")),
    Case("press-out-under-a-file", lambda tmp: ["press", "--out", str(tmp / "f" / "out")],
         INVALID, "is not a directory", _write("f", "a file\n")),
    Case("replicate-out-empty", lambda tmp: ["replicate", PROTOCOL, "--replicates", "2",
                                             "--out", ""], INVALID, "empty path"),
    # init: the name's rule, never over a file, a file name to write
    Case("init-name-with-a-space", lambda tmp: ["init", "my study", "--out", str(tmp / "s.yaml")],
         INVALID, "NAME (the protocol name) must be 1 to 32 letters"),
    Case("init-name-with-a-slash", lambda tmp: ["init", "../up"], INVALID, "(got '../up')"),
    Case("init-design-unknown", lambda tmp: ["init", "s", "--design", "quest"], USAGE,
         "argument --design: invalid choice: 'quest'"),
    Case("init-over-a-file", lambda tmp: ["init", "s", "--out", str(tmp / "s.yaml")], INVALID,
         "exists; give --force to overwrite it", _write("s.yaml", "mine\n")),
    Case("init-out-is-a-directory", lambda tmp: ["init", "s", "--out", str(tmp), "--force"],
         INVALID, "is a directory"),
    Case("init-out-under-a-file", lambda tmp: ["init", "s", "--out", str(tmp / "f" / "s.yaml")],
         INVALID, "cannot write it", _write("f", "a file\n")),
    # files in --out that lead out of it, or are directories
    Case("press-trace-links-outside", command("press"), INVALID,
         "trace.csv: resolves to", _out_with_link("trace.csv")),
    Case("press-figure-is-a-directory", command("press"), INVALID,
         "press.png: is a directory", _out_with_dir("press.png")),
    Case("control-metrics-links-outside", command("control"), INVALID,
         "metrics.json: resolves to", _out_with_link("metrics.json")),
    Case("identify-json-links-outside", command("identify"), INVALID,
         "identification.json: resolves to", _out_with_link("identification.json")),
    Case("calibrate-json-links-outside", command("calibrate", "--check"), INVALID,
         "calibration.json: resolves to", _out_with_link("calibration.json")),
    Case("replicate-summary-links-outside", replicate(), INVALID,
         "summary.json: resolves to", _out_with_link("summary.json")),
]


def _tree(root: Path) -> dict[str, bytes | str]:
    """Every path under root: file contents, link targets, "dir" for directories."""
    out: dict[str, bytes | str] = {}
    for p in sorted(root.rglob("*")):
        key = str(p.relative_to(root))
        if p.is_symlink():
            out[key] = "-> " + os.readlink(p)
        elif p.is_dir():
            out[key] = "dir"
        else:
            out[key] = p.read_bytes()
    return out


def _command_name(argv: list[str]) -> str:
    return argv[0]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_and_writes_nothing(case: Case, tmp_path: Path):
    case.setup(tmp_path)
    cwd = tmp_path / "cwd"  # a relative write would land here
    cwd.mkdir()
    before = _tree(tmp_path)
    argv = case.argv(tmp_path)
    kind = "command-line flags and output paths"
    try:
        out = subprocess.run([sys.executable, "-m", "psychoclick", *argv], capture_output=True,
                             text=True, cwd=cwd, timeout=HANG_S)
    except subprocess.TimeoutExpired:
        FUZZ.tried(kind, "hang")
        raise
    err = out.stderr
    FUZZ.outcome_of(kind, out.returncode, err)
    assert "Traceback" not in err, err
    assert out.returncode == case.code, err
    lines = [line for line in err.splitlines() if line.strip()]
    prefix = f"psychoclick {_command_name(argv)}: error: "
    if case.code == USAGE:
        # argparse's usage block (wrapped over several lines), then one error line
        assert lines[0].startswith(f"usage: psychoclick {_command_name(argv)}"), err
        assert [line for line in lines if ": error: " in line] == [lines[-1]], err
        assert lines[-1].startswith(prefix), err
    else:
        assert len(lines) == 1, err
        assert lines[0].startswith(prefix), err
    assert case.says in lines[-1], err
    assert _tree(tmp_path) == before  # nothing written, nothing removed


def test_the_cases_cover_every_command_that_writes():
    assert {_command_name(c.argv(Path("x"))) for c in CASES} == {
        "replicate", "press", "calibrate", "control", "identify", "init"}
    assert len(CASES) >= 30


# psychoclick.outputs on its own


def test_inside_accepts_a_new_file_and_returns_it_unchanged(tmp_path):
    out = tmp_path / "out"
    assert inside(out, out / "a.csv") == out / "a.csv"  # out need not exist yet
    out.mkdir()
    (out / "sub").mkdir()
    assert inside(out, out / "sub" / "b.csv") == out / "sub" / "b.csv"
    # a link from out to a directory inside it is fine
    (out / "link").symlink_to(out / "sub")
    assert inside(out, out / "link" / "c.csv") == out / "link" / "c.csv"


def test_inside_refuses_what_resolves_outside_or_is_a_directory(tmp_path):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "away").symlink_to(tmp_path / "elsewhere.txt")  # dangling: resolves anyway
    for path in (out / ".." / "x.csv", out / "away", tmp_path / "x.csv", out):
        with pytest.raises(OutputPathError, match="outside the output directory"):
            inside(out, path)
    with pytest.raises(OutputPathError, match=r"sub: is a directory"):
        inside(out, out / "sub")
    with pytest.raises(OutputPathError, match="away"):
        output_files(out, "fine.csv", "away")
    assert not (tmp_path / "elsewhere.txt").exists()


def test_out_dir_checks_create_nothing_until_asked(tmp_path):
    out = tmp_path / "a" / "b"
    assert check_out_dir(out) == out and not (tmp_path / "a").exists()
    assert make_out_dir(out).is_dir()
    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f", tmp_path / "f" / "sub", ""):
        with pytest.raises(OutputPathError):
            make_out_dir(bad)


def test_light_copies_of_limits_agree_with_the_model():
    """The parsers keep the drive's limit as a literal (importing it would load numpy)."""
    from psychoclick.cli import identify
    from psychoclick.physics.controller import VOLTAGE_LIMIT_V

    assert identify.VOLTAGE_LIMIT_V == VOLTAGE_LIMIT_V


# psychoclick.cli.arguments on its own


@pytest.mark.parametrize(("parse", "good", "bad"), [
    (arguments.seed, {"0": 0, str(2**63 - 1): 2**63 - 1}, ["-1", str(2**63), "1.5", "x"]),
    (arguments.finite_float, {"-2.5": -2.5, "0": 0.0}, ["nan", "inf", "-inf", "x"]),
    (arguments.positive_float, {"1e-9": 1e-9}, ["0", "-1", "nan", "inf"]),
    (arguments.nonnegative_float, {"0": 0.0, "3": 3.0}, ["-1e-9", "nan", "inf"]),
    (arguments.float_in(0.0, 10.0, low_open=True), {"10": 10.0, "1e-3": 1e-3},
     ["0", "10.5", "nan", "-inf"]),
    (arguments.int_in(2, 1000), {"2": 2, "1000": 1000}, ["1", "1001", "2.0"]),
    (arguments.replicates, {"100000": 100000}, ["0", "100001"]),
    (arguments.workers, {"64": 64}, ["0", "65"]),
])
def test_argument_types(parse, good, bad):
    for text, value in good.items():
        assert parse(text) == value
    for text in bad:
        with pytest.raises((argparse.ArgumentTypeError, ValueError)):
            parse(text)
