"""Protocol files: schema, every error at once with file:line, physical checks (issue 5)."""

from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from psychoclick.cli.main import main
from psychoclick.experiment.protocol import load_protocol, load_study, validate_file

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "protocols" / "paper.yaml"


def test_paper_protocol_is_the_published_study():
    study, ref = load_study(PAPER)
    assert study.participant_ids == tuple(f"P{i:02d}" for i in range(1, 11))
    assert study.design.repetitions == 10 and study.design.order == "random"
    assert study.design.practice == ("C1", "C2", "C0")
    c1 = study.conditions["C1"]
    assert (c1.f1_n, c1.f2_n, c1.u_b_m_s, c1.u_l_m_s, c1.drive_frequency_hz) == (0.4, 0.7, 0.3, 0.3, 34200)
    assert c1.condition.invert_bending_at == "f2" and study.conditions["C0"].condition.catch
    assert ref["C2"] == {"median_pct": 30, "std_pct": 19.11}
    assert ref["C1"]["mean_pct"] == 95


def test_constant_stimuli_protocol_expands_levels():
    study, _ = load_study(ROOT / "protocols" / "ub_threshold.yaml")
    levels = [n for n in study.conditions if n.startswith("C1@")]
    assert len(levels) == 6
    assert study.stimulus_parameter == "u_b_m_s"
    assert study.conditions["C1@0.05"].u_b_m_s == 0.05
    assert study.stimulus_levels["C1@0.4"] == 0.4


def _write(tmp_path, text, name="p.yaml"):
    f = tmp_path / name
    f.write_text(text)
    return f


BAD = """name: x
participants: {count: 3}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2, u_b_m_s: 5.0}
  C2: {bending_on: f3}
design:
  repetitons: 10
  order: shuffled
  practice: [C3]
stimulus: {f1_n: 0.7, f2_n: 0.5}
device: {drive_frequency_hz: 40000}
"""


def test_every_error_at_once_with_line_field_rule_and_value(tmp_path):
    f = _write(tmp_path, BAD)
    loaded, errors, warnings = validate_file(f)
    assert loaded is None
    text = "\n".join(errors)
    assert f"{f}:6: conditions.C2.bending_on: Input should be 'f1', 'f2' or 'never' (got 'f3')" in text
    assert f"{f}:8: design.repetitons: unknown key 'repetitons'; did you mean 'repetitions'?" in text
    assert f"{f}:9: design.order:" in text and "(got 'shuffled')" in text
    assert f"{f}:10: design.practice.0: names no condition" in text
    assert f"{f}:11: stimulus.f2_n: 'f2_n' must be greater than 'f1_n'" in text
    assert f"{f}:12: device.drive_frequency_hz: outside the plate's band" in text
    assert f"{f}:5: conditions.C1.u_b_m_s: needs" in text and "150 V limit" in text
    assert any("3 participant(s)" in w for w in warnings)


def test_voltage_limit_at_the_drive_frequency(tmp_path):
    text = PAPER.read_text().replace("u_b_m_s: 0.3 ", "u_b_m_s: 2.5 ")
    _, errors, _ = validate_file(_write(tmp_path, text))
    # C1 and C2 both drive U_B from the shared stimulus block: one error, at that line
    assert len(errors) == 1 and "stimulus.u_b_m_s: needs 162 V at 34200 Hz" in errors[0]


@pytest.mark.parametrize("text, words", [
    ("", "empty"),
    ("# only a comment\n", "empty"),
    ("name: [x\n", "not valid YAML"),
    ("name: x\n\tparticipants: 3\n", "tab"),
    ("- a\n- b\n", "must be a mapping"),
])
def test_bad_files_give_one_clear_line(tmp_path, capsys, text, words):
    f = _write(tmp_path, text)
    assert main(["validate", str(f)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert words in err[0] and str(f) in err[0]
    assert "Traceback" not in "\n".join(err)


def test_missing_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.yaml")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_validate_valid_exit_0(capsys):
    assert main(["validate", str(PAPER)]) == 0
    assert "valid" in capsys.readouterr().out


def test_run_validates_first(tmp_path, capsys):
    f = _write(tmp_path, BAD)
    assert main(["run", str(f), "--out", str(tmp_path / "s"), "--no-rerun"]) == 1
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def _mutate(base: dict, reps: int, order: str, u: float, f1: float, seed: int) -> dict:
    d = yaml.safe_load(yaml.safe_dump(base))
    d["design"]["repetitions"] = reps
    d["design"]["order"] = order
    d["stimulus"]["u_b_m_s"] = u
    d["stimulus"]["f1_n"] = f1
    d["stimulus"]["f2_n"] = f1 + 0.3
    d["seed"] = seed
    return d


@settings(max_examples=25, deadline=None)
@given(reps=st.integers(1, 20), order=st.sampled_from(["random", "fullRandom", "sequential"]),
       u=st.floats(0.05, 0.5), f1=st.floats(0.25, 1.0), seed=st.integers(0, 2**31))
def test_protocol_survives_load_dump_load(tmp_path_factory, reps, order, u, f1, seed):
    tmp = tmp_path_factory.mktemp("rt")
    base = yaml.safe_load(PAPER.read_text())
    f = tmp / "p.yaml"
    f.write_text(yaml.safe_dump(_mutate(base, reps, order, u, f1, seed)))
    first = load_protocol(f)
    g = tmp / "resolved.yaml"
    g.write_text(first.to_yaml(seed=first.model.seed))
    second = load_protocol(g)
    # the resolved record runs exactly what the source meant
    assert dict(second.conditions) == dict(first.conditions)
    assert second.design == first.design and second.population == first.population
    assert second.study() == first.study()
    assert second.model.stimulus.f2_n == pytest.approx(f1 + 0.3)


F2_CASE = """name: f2case
participants: {count: 5}
stimulus: {f1_n: 0.4}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C1_firm: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2, f1_n: 0.5}
  C1_late: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2, f1_n: 0.8}
design: {repetitions: 1}
"""


def test_f2_default_follows_each_conditions_f1_in_validate_run_and_record(tmp_path):
    """f2 = f1 + 0.3 N for a condition that overrides f1 (issue 12): validate, the resolved
    record and the session all run with the same f2."""
    from psychoclick.session.runner import run_session

    f = _write(tmp_path, F2_CASE)
    resolved, errors, _ = validate_file(f)
    assert errors == []
    specs = resolved.conditions
    assert specs["C1"].f2_n == pytest.approx(0.7)
    assert specs["C1_firm"].f2_n == pytest.approx(0.8)
    assert specs["C1_late"].f2_n == pytest.approx(1.1)
    summary = run_session(f, out=tmp_path / "s", progress=False)
    assert summary.status == "complete"
    record = load_protocol(summary.path / "protocol.yaml")
    assert record.conditions["C1_firm"].f2_n == pytest.approx(0.8)
    assert yaml.safe_load((summary.path / "protocol.yaml").read_text())["conditions"]["C1_late"]["f2_n"] \
        == pytest.approx(1.1)
    import pandas as pd

    rows = pd.read_csv(summary.path / "trials.csv")
    by = rows.groupby("condition")["f2_n"].unique()
    assert by["C1_firm"] == pytest.approx([0.8]) and by["C1_late"] == pytest.approx([1.1])
    assert by["C1"] == pytest.approx([0.7])


def test_an_explicit_shared_f2_below_a_conditions_f1_fails_validate_not_run(tmp_path):
    f = _write(tmp_path, F2_CASE.replace("stimulus: {f1_n: 0.4}", "stimulus: {f1_n: 0.4, f2_n: 0.7}"))
    resolved, errors, _ = validate_file(f)
    assert resolved is None
    assert any("conditions.C1_late.f2_n: 'f2_n' must be greater than 'f1_n' (got f1_n=0.8, f2_n=0.7)"
               in e for e in errors), errors


def test_a_level_of_f1_keeps_the_gap_and_adaptive_levels_use_the_same_rule():
    from psychoclick.device.trial_spec import TrialSpec, apply_level

    spec = TrialSpec(f1_n=0.4, f2_n=0.6)
    assert apply_level(spec, "f1_n", 0.5).f2_n == pytest.approx(0.7)
    assert apply_level(spec, "f2_minus_f1_n", 0.1).f2_n == pytest.approx(0.5)
    u = apply_level(spec, "u_m_s", 0.2)
    assert (u.u_b_m_s, u.u_l_m_s) == (0.2, 0.2)


def test_the_protocol_is_read_once_per_load(tmp_path, monkeypatch):
    """One load reads the protocol and the population file once (it was 5 times)."""
    import psychoclick.experiment.protocol as protocol
    import psychoclick.yaml_lines as yl

    calls = {"yaml": 0, "population": 0}
    real_yaml, real_pop = yl.load_yaml_with_lines, protocol.load_population

    def count_yaml(*a, **k):
        calls["yaml"] += 1
        return real_yaml(*a, **k)

    def count_pop(*a, **k):
        calls["population"] += 1
        return real_pop(*a, **k)

    monkeypatch.setattr(protocol, "load_yaml_with_lines", count_yaml)
    monkeypatch.setattr(protocol, "load_population", count_pop)
    load_protocol(PAPER)
    assert calls == {"yaml": 1, "population": 1}


def test_an_adaptive_procedure_is_parsed_once_and_its_error_has_file_line(tmp_path):
    text = (ROOT / "protocols" / "ub_staircase.yaml").read_text()
    assert "n_up: 1" in text
    f = _write(tmp_path, text.replace("n_up: 1", "n_up: 0"))
    resolved, errors, _ = validate_file(f)
    assert resolved is None
    line = 1 + text[:text.index("      staircase:")].count("\n")  # the procedure's own line
    assert len(errors) == 1 and f":{line}: design.adaptive.procedures.staircase: 'n_up' must be " \
        f"at least 1 (got n_up=0)" in errors[0]
    good = load_protocol(ROOT / "protocols" / "ub_staircase.yaml")
    assert set(good.adaptive.procedures) == set(good.model.design.adaptive.procedures)


def test_the_device_backend_is_a_protocol_field_checked_by_validate(tmp_path):
    text = PAPER.read_text().replace("  fidelity: averaged\n", "  fidelity: averaged\n  backend: serial\n")
    resolved, errors, _ = validate_file(_write(tmp_path, text))
    assert resolved is None and any("'backend: serial' needs the device's 'url'" in e for e in errors)
    ok = text.replace("  backend: serial\n", "  backend: serial\n  url: socket://127.0.0.1:40123\n")
    resolved, errors, _ = validate_file(_write(tmp_path, ok, "ok.yaml"))
    assert errors == [] and resolved.device_url == "socket://127.0.0.1:40123"
    assert load_protocol(PAPER).device_url is None
