"""psychoclick export --format psychopy: PsychoPy's ExperimentHandler columns, every
trials.csv value unchanged."""

import csv

from psychoclick.cli import main as cli
from psychoclick.export.psychopy import COUNTERS, psychopy_date
from psychoclick.record.format import TRIAL_COLUMN_NAMES, TRIALS_FILE


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_one_csv_per_participant_with_psychopy_columns(session_dir, tmp_path):
    out = tmp_path / "pp"
    assert cli.main(["export", str(session_dir), "--format", "psychopy", "--out", str(out)]) == 0
    files = sorted(out.iterdir())
    assert [f.name.split("_paper")[0].split("_exp_small_")[0] for f in files] == ["P01", "P_02"]
    source = _rows(session_dir / TRIALS_FILE)
    for f in files:
        rows = _rows(f)
        header = next(csv.reader(open(f)))
        assert len(header) == len(set(header))
        for c in ("participant", "date", "expName", "trials.thisN", "trials.thisRepN",
                  "trials.thisTrialN", "trials.thisIndex", "key_resp.keys", "key_resp.corr",
                  "key_resp.rt", "condition", *TRIAL_COLUMN_NAMES):
            assert c in header, c
        mine = [r for r in source if r["participant"] == rows[0]["participant"]]
        assert len(rows) == len(mine)
        for r, s in zip(rows, mine, strict=True):
            assert {c: r[c] for c in TRIAL_COLUMN_NAMES} == s  # the same text
            assert r["key_resp.keys"] == {"yes": "y", "no": "n"}[s["response"]]
            assert r["key_resp.corr"] == ("1" if s["correct"] == "True" else "0")
            assert r["key_resp.rt"] == "" and r["expName"] == "exp_small"
        main = [r for r in rows if r["is_practice"] == "False"]
        assert [int(r["trials.thisN"]) for r in main] == list(range(len(main)))
        assert {r["trials.thisRepN"] for r in main} == {"0", "1"}
        assert all(r["practice.thisN"] == "" for r in main)
        practice = [r for r in rows if r["is_practice"] == "True"]
        assert practice and all(r["trials.thisN"] == "" for r in practice)
        for r in main:  # thisIndex: the condition's row in the protocol's conditions
            assert r["trials.thisIndex"] == str(["C0", "C1", "C2"].index(r["condition"]))
        assert all(len(r[f"trials.{c}"]) > 0 for r in main for c in COUNTERS)


def test_psychopy_date_format():
    assert psychopy_date("2026-12-16T04:23:28.031569Z") == "2026-12-16_04h23.28.031"


def test_refusals(session_dir, tmp_path, capsys):
    out = tmp_path / "x"
    out.mkdir()
    (out / "keep").write_text("")
    assert cli.main(["export", str(session_dir), "--format", "psychopy", "--out", str(out)]) == 1
    assert "not empty" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep"]
    assert cli.main(["export", str(session_dir), str(session_dir), "--format", "psychopy",
                     "--out", str(tmp_path / "y")]) == 1
    assert "given twice" in capsys.readouterr().err
    assert cli.main(["export", str(tmp_path), "--out", str(tmp_path / "z")]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "does not verify" in err
    assert not (tmp_path / "y").exists() and not (tmp_path / "z").exists()


def test_a_persons_keys_and_response_times(human_session_dir, tmp_path):
    """key_resp.keys is the key as typed, key_resp.rt the response time in seconds; the
    64-bit seeds keep every digit (the same text as trials.csv)."""
    out = tmp_path / "pp"
    assert cli.main(["export", str(human_session_dir), "--format", "psychopy", "--out", str(out)]) == 0
    source = _rows(human_session_dir / TRIALS_FILE)
    (f,) = out.iterdir()
    rows = _rows(f)
    assert [r["key_resp.keys"] for r in rows] == [s["response_key"] for s in source]
    assert {r["key_resp.keys"] for r in rows} == {"y", "Y", "n"}
    assert [float(r["key_resp.rt"]) for r in rows] == [0.25 + 0.125 * i for i in range(len(rows))]
    assert [r["seed"] for r in rows] == [s["seed"] for s in source]
    assert max(int(r["seed"]) for r in rows) > 2**53  # a seed a double would round
