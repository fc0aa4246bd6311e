"""psychoclick export --format bids: the official validator accepts the dataset (no error),
the behavioural values are trials.csv's text, the traces are the stored samples."""

import csv
import gzip
import json
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest
from support import HANG_S

from psychoclick.cli import main as cli
from psychoclick.export.labels import labels
from psychoclick.export.physio import COLUMNS
from psychoclick.record.format import TRACES_FILE, TRIAL_COLUMN_NAMES, TRIALS_FILE
from psychoclick.session.runner import run_session


def _tsv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def _validate(validator, dataset) -> dict:
    done = subprocess.run([str(validator), str(dataset), "--json"], capture_output=True,
                          text=True, timeout=HANG_S)
    report = json.loads(done.stdout)
    errors = report["issues"]["errors"]
    assert done.returncode == 0 and errors == [], json.dumps(errors, indent=1)[:4000]
    return report


@pytest.fixture(scope="module")
def dataset(session_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("bids") / "ds"
    assert cli.main(["export", str(session_dir), "--out", str(out)]) == 0
    return out


def test_the_validator_accepts_the_dataset(dataset, bids_validator, capsys):
    report = _validate(bids_validator, dataset)
    with capsys.disabled():  # what is left: warnings, listed in the test output
        for w in report["issues"]["warnings"]:
            print(f"\nbids-validator warning: {w['key']}: {w['reason'][:120]}")


def test_beh_values_are_the_sessions_text(dataset, session_dir):
    with open(session_dir / TRIALS_FILE, newline="") as fh:
        source = list(csv.DictReader(fh))
    assert _tsv(dataset / "participants.tsv") == [
        {"participant_id": "sub-P01", "source_id": "P01"},
        {"participant_id": "sub-P02", "source_id": "P_02"}]
    for pid, sub in labels(["P01", "P_02"]).items():
        rows = _tsv(dataset / f"sub-{sub}/beh/sub-{sub}_task-expsmall_beh.tsv")
        mine = [r for r in source if r["participant"] == pid]
        assert [{c: r[c] for c in TRIAL_COLUMN_NAMES} for r in rows] == \
            [{c: (v if v != "" else "n/a") for c, v in r.items()} for r in mine]
        side = json.loads((dataset / f"sub-{sub}/beh/sub-{sub}_task-expsmall_beh.json").read_text())
        assert side["seed"]["Format"] == "string"
        assert side["u_b_m_s"]["Units"] == "m/s"
        assert set(side["response"]["Levels"]) <= {"yes", "no"}
        assert set(side["is_catch"]["Levels"]) == {"True", "False"}
        assert all(c in side and side[c]["Description"] for c in TRIAL_COLUMN_NAMES)


def test_physio_files_hold_the_stored_samples(dataset, session_dir):
    traces = pq.read_table(session_dir / TRACES_FILE)  # a small session: fine in a test
    beh = dataset / "sub-P02" / "beh"
    files = sorted(beh.glob("*_physio.tsv.gz"))
    assert len(files) == len(_tsv(beh / "sub-P02_task-expsmall_beh.tsv"))
    f = files[1]
    i = int(f.name.split("recording-trial")[1].split("_")[0])
    side = json.loads(f.with_name(f.name.replace(".tsv.gz", ".json")).read_text())
    assert side["SamplingFrequency"] == 10000 and side["Columns"] == [c.name for c in COLUMNS]
    with gzip.open(f, "rt") as fh:
        data = np.loadtxt(fh, delimiter="\t", dtype=np.float64)
    mask = (np.asarray(traces["participant"]) == "P_02") & (np.asarray(traces["trial_index"]) == i)
    for k, c in enumerate(side["Columns"]):
        stored = np.asarray(traces[c])[mask]
        assert np.array_equal(data[:, k].astype(stored.dtype), stored), c
    assert side["StartTime"] == pytest.approx(float(np.asarray(traces["t_s"])[mask][0]), abs=1e-7)


def test_two_sessions_of_the_same_participants_get_a_ses_level(session_dir, tmp_path,
                                                                 bids_validator):
    again = run_session(session_dir / "protocol.yaml", out=tmp_path / "s",
                        progress=False, seed=12).path
    out = tmp_path / "ds"
    assert cli.main(["export", str(session_dir), str(again), "--out", str(out)]) == 0
    sessions = _tsv(out / "sub-P01" / "sub-P01_sessions.tsv")
    assert [s["source_session"] for s in sessions] == sorted([session_dir.name, again.name])
    for s in sessions:
        assert (out / "sub-P01" / s["session_id"] / "beh").is_dir()
    _validate(bids_validator, out)


def test_a_persons_keys_and_response_times_are_described_and_validate(human_session_dir,
                                                                      session_dir, tmp_path,
                                                                      bids_validator):
    out = tmp_path / "ds"
    assert cli.main(["export", str(human_session_dir), "--out", str(out)]) == 0
    beh = out / "sub-P01" / "beh" / "sub-P01_task-expsmall_beh"
    rows = _tsv(beh.with_suffix(".tsv"))
    with open(human_session_dir / TRIALS_FILE, newline="") as fh:
        source = list(csv.DictReader(fh))
    assert [(r["response_key"], r["rt_s"]) for r in rows] == \
        [(s["response_key"], s["rt_s"]) for s in source]
    assert float(rows[1]["rt_s"]) == 0.375
    side = json.loads(beh.with_suffix(".json").read_text())
    assert side["rt_s"]["Units"] == "s" and side["rt_s"]["Format"] == "number"
    assert side["response_key"]["Format"] == "string" and "Units" not in side["response_key"]
    _validate(bids_validator, out)
    # the participant model presses no key: n/a in the model session's export
    model = tmp_path / "model"
    assert cli.main(["export", str(session_dir), "--out", str(model)]) == 0
    rows = _tsv(model / "sub-P01" / "beh" / "sub-P01_task-expsmall_beh.tsv")
    assert {(r["response_key"], r["rt_s"]) for r in rows} == {("n/a", "n/a")}
