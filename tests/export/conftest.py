"""A small real session (2 participants, 1 repetition, a practice trial) shared by the
export tests, and the official BIDS validator (npm ``bids-validator@1``), installed once
into ``.cache/npm`` of the repository when npm is present."""

from __future__ import annotations

import shutil
import subprocess
import warnings
from pathlib import Path

import pytest
from support import NPM_CACHE, VALIDATOR, VALIDATOR_PACKAGE, install_lock

from psychoclick.session.responders import Response
from psychoclick.session.runner import run_session

SMALL = """name: exp_small
seed: 11
participants: {ids: [P01, P_02]}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
  C2: {bending_on: f2}
design: {repetitions: 2, practice: [C1]}
"""


@pytest.fixture(scope="session")
def session_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("export")
    protocol = tmp / "exp_small.yaml"
    protocol.write_text(SMALL)
    return run_session(protocol, out=tmp / "sessions", progress=False).path


def scripted_person(person, draw, result, i, n) -> Response:
    """A person's answers, scripted: keys as typed (either case) and response times."""
    yes = i % 3 != 2
    return Response(answer=yes, key=("Y" if i % 2 else "y") if yes else "n", rt_s=0.25 + 0.125 * i)


@pytest.fixture(scope="session")
def human_session_dir(tmp_path_factory) -> Path:
    """The same protocol answered by a (scripted) person: response_key and rt_s recorded."""
    tmp = tmp_path_factory.mktemp("export_human")
    protocol = tmp / "exp_small.yaml"
    protocol.write_text(SMALL)
    return run_session(protocol, out=tmp / "sessions", progress=False,
                       participant_ids=["P01"], responder=scripted_person).path


@pytest.fixture(scope="session")
def bids_validator() -> Path:
    """The validator's executable; installs it if absent (one process at a time), saying so
    in a warning of the run's summary."""
    if VALIDATOR.exists():
        return VALIDATOR
    npm = shutil.which("npm")
    if npm is None:
        pytest.skip(f"npm not found: cannot install the BIDS validator ({VALIDATOR_PACKAGE})")
    with install_lock("npm"):
        if VALIDATOR.exists():  # another test process installed it
            return VALIDATOR
        NPM_CACHE.mkdir(parents=True, exist_ok=True)
        print(f"\nexport tests: npm install {VALIDATOR_PACKAGE} into {NPM_CACHE} ...", flush=True)
        done = subprocess.run([npm, "install", "--prefix", str(NPM_CACHE), "--no-audit",
                               "--no-fund", VALIDATOR_PACKAGE], capture_output=True, text=True,
                              timeout=900)
        if done.returncode != 0 or not VALIDATOR.exists():
            pytest.fail(f"npm install {VALIDATOR_PACKAGE} failed:\n{done.stderr[-2000:]}")
        warnings.warn(f"the BIDS export tests installed {VALIDATOR_PACKAGE} with npm into "
                      f"{NPM_CACHE}", UserWarning, stacklevel=1)
    return VALIDATOR
