"""psychoclick.adaptive's face: the base layer both the runner and the report import."""

from __future__ import annotations

import subprocess
import sys

import psychoclick.adaptive as adaptive


def test_every_public_name_loads_from_its_module() -> None:
    for name in adaptive.__all__:
        value = getattr(adaptive, name)
        assert value.__module__ == f"psychoclick.adaptive.{adaptive._WHERE[name]}", name
    assert sorted(adaptive.__all__) == sorted(adaptive._WHERE)


def test_a_design_or_a_protocol_without_procedures_does_not_import_scipy() -> None:
    # every protocol imports the design (psychoclick.experiment.study); the procedures pull
    # scipy, which a fixed design need not load
    code = ("import sys, psychoclick.adaptive.design, psychoclick.experiment.study; "
            "print('scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
