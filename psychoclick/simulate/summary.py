"""How a statistic's distribution over simulated replications is summarised: the one
definition of its quantiles (5, 50, 95 %) and of a reference value's percentile among them,
for ``calibrate``, ``replicate`` and the adaptive predictions."""

from __future__ import annotations

import numpy as np

QUANTILES = {"q05": 0.05, "q50": 0.5, "q95": 0.95}


def quantiles(values, prefix: str = "") -> dict[str, float]:
    """{"q05": ..., "q50": ..., "q95": ...} of ``values`` (keys prefixed by ``prefix``)."""
    v = np.asarray(values, dtype=float)
    return {f"{prefix}{k}": float(np.quantile(v, q)) for k, q in QUANTILES.items()}


def percentile_of(values, target: float) -> float:
    """Mid-rank percentile of ``target`` among ``values`` (ties count half)."""
    v = np.asarray(values, dtype=float)
    return float(100 * (np.mean(v < target) + 0.5 * np.mean(v == target)))
