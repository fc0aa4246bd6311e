"""The malformed-file corpus (tests/experiment/fuzz_corpus.py, issue 13): every case is
refused with one line per problem, no traceback, within 2 s.

Protocols go through ``psychoclick validate`` as ``python -m psychoclick`` runs it (the
command line's ``main``, in this process: a subprocess per case would cost the suite a
minute of start-ups; ``test_the_worst_cases_in_a_real_process`` runs the nastiest ones as
subprocesses), plate and population files through ``load_plate`` / ``load_population``.
A SIGALRM turns a hang into a failure instead of a stuck suite.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
from experiment.fuzz_corpus import CASES
from support import FUZZ, HANG_S

from psychoclick.cli.main import main
from psychoclick.errors import PsychoclickError
from psychoclick.participant.population import load_population
from psychoclick.physics.plate import load_plate

ROOT = Path(__file__).resolve().parents[2]


class Hang(Exception):
    pass


@contextmanager
def deadline(seconds: int):
    def alarm(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_the_corpus_is_large_and_names_are_unique():
    names = [c[0] for c in CASES]
    assert len(names) == len(set(names))
    assert len(CASES) >= 80
    assert {n.split("-")[0] for n in names} == {"protocol", "plate", "population"}


def _write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    f = tmp_path / f"{name}.yaml"
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content, encoding="utf-8")
    return f


def _check_lines(lines: list[str], path: Path, words: tuple[str, ...]) -> None:
    assert len(lines) == len(words), "\n".join(lines)
    left = list(lines)
    for w in words:
        hit = next((ln for ln in left if w in ln), None)
        assert hit is not None, f"{w!r} not in:\n" + "\n".join(lines)
        left.remove(hit)
    for ln in lines:
        assert ln.startswith(f"{path}"), ln


@pytest.mark.parametrize("name, content, words", CASES, ids=[c[0] for c in CASES])
def test_a_malformed_file_is_refused_in_one_line_per_problem(tmp_path, capsys, monkeypatch, name,
                                                             content, words):
    kind = name.split("-")[0]
    monkeypatch.chdir(tmp_path)
    f = _write(tmp_path, name, content)
    outcome = "traceback"
    try:
        with deadline(HANG_S):
            if kind == "protocol":
                code = main(["validate", str(f)])
                captured = capsys.readouterr()
                assert code == 1, captured.out
                err = captured.err.strip().splitlines()
                assert err[-1].startswith(f"{f}: {len(err) - 1} error(s)")
                lines = err[:-1]
            else:
                load = load_plate if kind == "plate" else load_population
                with pytest.raises(PsychoclickError) as exc:
                    load(f)
                lines = str(exc.value).splitlines()
        outcome = "one-line error"
    except Hang:
        outcome = "hang"
        raise
    finally:
        FUZZ.tried(f"{kind} file corpus", outcome)
    assert "Traceback" not in "\n".join(lines)
    _check_lines(lines, f, words)


WORST = ["protocol-billion-laughs", "protocol-recursive-alias", "protocol-nested-5000",
         "protocol-complex-key-list", "protocol-binary", "protocol-duplicate-top-key"]


@pytest.mark.parametrize("name", WORST)
def test_the_worst_cases_in_a_real_process(tmp_path, name):
    content, words = next((c, w) for n, c, w in CASES if n == name)
    f = _write(tmp_path, name, content)
    r = subprocess.run([sys.executable, "-m", "psychoclick", "validate", str(f)], cwd=ROOT,
                       capture_output=True, text=True, timeout=HANG_S)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    _check_lines(r.stderr.strip().splitlines()[:-1], f, words)


def test_a_fifo_does_not_hang_validate(tmp_path, capsys):
    import os

    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    with deadline(HANG_S):
        assert main(["validate", str(fifo)]) == 1
        with pytest.raises(PsychoclickError, match="not a regular file"):
            load_plate(fifo)
        with pytest.raises(PsychoclickError, match="not a regular file"):
            load_population(fifo)
    assert "not a regular file" in capsys.readouterr().err
