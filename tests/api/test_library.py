"""psychoclick as a library (issue 27 item 1): the README's example runs as written; the
functions at the package root are the commands' (same rows, same checks); simulate_study is
right for every design; importing the package loads nothing heavy."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import psychoclick as pc
from psychoclick.record.format import FORMAT_COLUMNS, TRIAL_COLUMN_NAMES, seed_columns

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Use as a library"):text.index("## Commands")]
    (code,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    exec(compile(code, "README.md (Use as a library)", "exec"), {})
    assert (tmp_path / "sessions" / "report-example" / "report.md").is_file()


def test_importing_psychoclick_loads_nothing_heavy():
    out = subprocess.run([sys.executable, "-c", "import sys, psychoclick; "
                          "print(sorted(m for m in ('numpy', 'pandas', 'numba', 'scipy') "
                          "if m in sys.modules))"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_every_public_function_has_numpydoc_sections():
    import inspect

    for name in pc._API:
        obj = getattr(pc, name)
        if inspect.isclass(obj):
            continue
        doc = inspect.getdoc(obj) or ""
        for part in ("Parameters", "Returns") if inspect.signature(obj).parameters else ("Returns",):
            assert f"{part}\n----" in doc, (name, part)
        if name not in ("protocol_names",):
            assert "Raises\n------" in doc, name


def test_a_shipped_protocol_by_name_and_an_unknown_one():
    assert set(pc.protocol_names()) >= {"paper", "ub_threshold", "ub_staircase"}
    assert pc.load_protocol("paper").name == "paper"
    from psychoclick.errors import ProtocolError

    with pytest.raises(ProtocolError, match="neither a protocol file nor a shipped protocol"):
        pc.load_protocol("no-such-study")


@pytest.mark.parametrize("name,ids", [("ub_staircase", ["P01", "P02"]),
                                      ("ub_threshold", ["P03"]), ("paper", ["P01", "P10"])])
def test_simulate_study_gives_the_rows_of_a_session(tmp_path, name, ids):
    """Every design, adaptive ones included: the levels the procedures chose, the answers,
    the features, the seeds; the session's rows but for its wall clock, name and hash."""
    rows = pc.simulate_study(name, participants=ids)
    summary = pc.run_session(name, out=tmp_path, participants=ids, rerun=False,
                             progress=False)
    session = pc.read_session(summary.path)
    keep = seed_columns(TRIAL_COLUMN_NAMES)
    pd.testing.assert_frame_equal(rows[keep].reset_index(drop=True),
                                  session.trials[keep].reset_index(drop=True))
    if name == "ub_staircase":
        assert set(rows["procedure"]) >= {"staircase", "quest"}
        assert rows["stimulus_level"].nunique() > 10


def test_read_session_types_every_column_and_reads_older_formats():
    fixtures = ROOT / "tests" / "fixtures" / "sessions"
    for version in (1, 2):
        (path,) = (fixtures / f"format-{version}").iterdir()
        s = pc.read_session(path)
        assert s.format_version == version
        assert list(s.trials.columns) == list(TRIAL_COLUMN_NAMES)
        assert s.trials["is_practice"].dtype == bool and str(s.trials["seed"].dtype) == "Int64"
        assert s.trials["peak_force_n"].dtype == "float64"
        assert set(s.trials["responder"]) == {"model"}
        missing = [c for c in TRIAL_COLUMN_NAMES if c not in FORMAT_COLUMNS[version]]
        assert all(s.trials[c].isna().all() or (s.trials[c] == "").all() for c in missing
                   if c not in ("responder", "valid"))
        assert s.trials["valid"].all()  # every trial of an older format counted
        first = s.trials.iloc[0]
        trace = s.traces(first["participant"], int(first["trial_index"]))
        assert len(trace) > 100 and trace["t_s"].is_monotonic_increasing
        assert s.protocol.name == "tiny" and s.verify().ok, s.verify().problems


def test_press_as_a_result_object():
    import matplotlib

    matplotlib.use("Agg")
    one = pc.press(condition="C2", seed=3)
    frame = one.to_pandas()
    assert {"t_s", "force_n", "u_bd_m_s", "lateral_force_n"} <= set(frame.columns)
    assert one.events.t_f2_s is not None
    figure = one.plot()
    assert figure.axes
    from psychoclick.errors import ParameterError

    with pytest.raises(ParameterError, match="'condition' must be one of"):
        pc.press(condition="C7")
