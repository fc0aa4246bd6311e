"""analysis.cli: the report's command line is light and agrees with report()."""

from __future__ import annotations

import subprocess
import sys

from analysis import cli


def test_choices_and_defaults_are_those_of_the_report():
    import inspect

    from analysis import report
    from analysis.psychometric import SIGMOIDS

    assert cli.FORMATS == report.FORMATS
    assert cli.DEFAULT_BOOTSTRAP == report.DEFAULT_BOOTSTRAP
    assert cli.MAX_BOOTSTRAP == report.MAX_BOOTSTRAP
    assert cli.SIGMOIDS == SIGMOIDS
    defaults = {k: p.default for k, p in inspect.signature(report.report).parameters.items()}
    assert defaults["formats"] == cli.FORMATS and defaults["bootstrap"] == cli.DEFAULT_BOOTSTRAP
    assert defaults["seed"] == cli.DEFAULT_SEED and defaults["sigmoid"] == cli.DEFAULT_SIGMOID


def test_parsing_imports_nothing_heavy():
    code = ("import sys; from analysis.cli import build_parser; "
            "build_parser().parse_args(['x', '--out', 'y']); "
            "print(sorted(m for m in ('numpy', 'pandas', 'scipy', 'statsmodels', 'matplotlib', "
            "'psychoclick') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_options_before_or_after_the_directories():
    a = cli.build_parser().parse_args(["--out", "X", "s1", "s2", "--seed", "3"])
    b = cli.build_parser().parse_args(["s1", "s2", "--out", "X", "--seed", "3"])
    assert vars(a) == vars(b)
    assert [str(p) for p in a.session_dirs] == ["s1", "s2"] and str(a.out) == "X"
