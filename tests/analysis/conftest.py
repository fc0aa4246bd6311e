"""Headless Chromium for the report page tests (test_browser.py), driven by playwright.

Playwright's own browser download does not work everywhere (no network, no glibc it knows),
so the tests use the system's Chromium: Debian's ``chromium`` package, installed here with
apt-get when it is missing and we are root (as in CI), saying so on the terminal. Without
root and without Chromium the browser tests are skipped, saying why.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import warnings
from pathlib import Path

import pytest
from support import CHROMIUM_PACKAGE, HANG_S, R_PACKAGES, install_lock


@pytest.fixture(scope="session")
def chromium() -> str:
    """The system Chromium's executable; installs it with apt-get if absent (one process at
    a time), saying so in a warning of the run's summary."""
    found = shutil.which("chromium")
    if found is not None:
        return found
    apt = shutil.which("apt-get")
    if not (hasattr(os, "geteuid") and os.geteuid() == 0) or apt is None:
        pytest.skip("chromium not found and cannot install it (needs root and apt-get)")
    with install_lock(CHROMIUM_PACKAGE):
        found = shutil.which("chromium")  # another test process may have installed it
        if found is not None:
            return found
        print(f"\nanalysis tests: apt-get install -y {CHROMIUM_PACKAGE} ...", flush=True)
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        done = subprocess.run(
            [apt, "install", "-y", CHROMIUM_PACKAGE],
            capture_output=True,
            text=True,
            timeout=1800,
            env=env,
        )
        if done.returncode != 0:
            # A fresh CI image has no package lists yet.
            subprocess.run([apt, "update"], capture_output=True, timeout=900, env=env)
            done = subprocess.run(
                [apt, "install", "-y", CHROMIUM_PACKAGE],
                capture_output=True,
                text=True,
                timeout=1800,
                env=env,
            )
        found = shutil.which("chromium")
        if done.returncode != 0 or found is None:
            pytest.fail(f"apt-get install {CHROMIUM_PACKAGE} failed:\n{done.stderr[-2000:]}")
        warnings.warn(f"the report page tests installed {CHROMIUM_PACKAGE} with apt-get "
                      f"({found})", UserWarning, stacklevel=1)
    return found


@pytest.fixture(scope="session")
def rscript() -> str:
    """Rscript with lme4 loadable: Debian's r-base-core and r-cran-lme4, installed with
    apt-get when missing and we are root (as in CI), one process at a time, saying so in a
    warning of the run's summary; skipped otherwise."""
    from analysis.lme4_oracle import has_lme4

    if has_lme4():
        return shutil.which("Rscript")
    apt = shutil.which("apt-get")
    if not (hasattr(os, "geteuid") and os.geteuid() == 0) or apt is None:
        pytest.skip("Rscript with lme4 not found and cannot install it (needs root and apt-get)")
    with install_lock("r-lme4"):
        if has_lme4():  # another test process may have installed it
            return shutil.which("Rscript")
        print(f"\nanalysis tests: apt-get install -y --no-install-recommends "
              f"{' '.join(R_PACKAGES)} ...", flush=True)
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        command = [apt, "install", "-y", "--no-install-recommends", *R_PACKAGES]
        done = subprocess.run(command, capture_output=True, text=True, timeout=1800, env=env)
        if done.returncode != 0:
            # A fresh CI image has no package lists yet.
            subprocess.run([apt, "update"], capture_output=True, timeout=900, env=env)
            done = subprocess.run(command, capture_output=True, text=True, timeout=1800,
                                  env=env)
        if done.returncode != 0 or not has_lme4():
            pytest.fail(f"apt-get install {' '.join(R_PACKAGES)} failed:\n{done.stderr[-2000:]}")
        warnings.warn(f"the GLMM tests installed {' '.join(R_PACKAGES)} with apt-get "
                      f"({shutil.which('Rscript')})", UserWarning, stacklevel=1)
    return shutil.which("Rscript")


@pytest.fixture(scope="session")
def browser(chromium):
    """One headless Chromium for the session (playwright, from the test extra)."""
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install -e '.[test]')"
    )
    with sync_api.sync_playwright() as p:
        launched = p.chromium.launch(
            executable_path=chromium, args=["--headless=new", "--no-sandbox"],
            timeout=HANG_S * 1000,  # playwright: 30 s unless told
        )
        yield launched
        launched.close()


SMALL_ADAPTIVE = """name: small_adaptive
seed: 5
participants: {count: 2, population: paper}
conditions:
  C0: {catch: true}
  C1: {bending_on: f1, longitudinal_on: f1, invert_bending_at: f2}
design:
  practice: [C1]
  adaptive:
    condition: C1
    parameter: u_b_m_s
    interleave: random
    catch_condition: C0
    catch_every: 4
    procedures:
      stairs:
        method: staircase
        start: 0.3
        step_sizes: [0.08, 0.04]
        step_type: lin
        n_up: 1
        n_down: 2
        min_value: 0.005
        max_value: 0.5
        n_reversals: 4
        max_trials: 16
      quest:
        method: quest
        scale: log10
        start_guess: -0.82
        start_sd: 0.3
        gamma: 0.03
        p_threshold: 0.75
        beta: 3.5
        delta: 0.01
        grain: 0.005
        range: 3.0
        psychometric: normal
        n_trials: 8
        min_value: -2.301
        max_value: -0.301
"""


@pytest.fixture(scope="session")
def adaptive_session(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("adaptive")
    protocol = tmp / "small_adaptive.yaml"
    protocol.write_text(SMALL_ADAPTIVE)
    from psychoclick.session.runner import run_session

    return run_session(protocol, out=tmp / "sessions", progress=False).path
