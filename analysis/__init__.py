"""Statistics report of psychoclick sessions (issue 7): Table 1, Figure 13 and inference.

Public API:
- ``from analysis.report import report, ReportResult``; the function is not re-exported
  here, where ``analysis.report`` names the module; its command line (``psychoclick report``,
  ``python -m analysis``) is :mod:`analysis.cli`;
- :func:`paired_success_test`, :func:`wilson_interval` (:mod:`.stats`);
- :func:`fit_psychometric`, :class:`PsychometricFit` (:mod:`.psychometric`);
- :func:`detection_indices` (:mod:`.sdt`);
- :class:`ReportError`, :class:`ReportWarning` (:mod:`.errors`).

The other names are importable from here too, resolved on first use (PEP 562), so that
``from analysis.stats import paired_success_test`` does not pay for importing matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PsychometricFit": "analysis.psychometric",
    "ReportError": "analysis.errors",
    "ReportWarning": "analysis.errors",
    "detection_indices": "analysis.sdt",
    "fit_psychometric": "analysis.psychometric",
    "paired_success_test": "analysis.stats",
    "wilson_interval": "analysis.stats",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'analysis' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
