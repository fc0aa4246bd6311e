"""Parameter covariance of a nonlinear least-squares fit (the circle and phase fits)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import OptimizeResult


def fit_covariance(res: OptimizeResult, n: int) -> np.ndarray:
    """Covariance of the parameters of ``scipy.optimize.least_squares`` result ``res`` on n
    residuals: (J^T J)^-1 * SSR / (n - p), the Gauss-Newton linearisation at the optimum
    with the residual variance estimated from the fit. NaN when n <= p (no degrees of
    freedom left for the variance)."""
    jac = np.atleast_2d(res.jac)
    p = jac.shape[1]
    if n <= p:
        return np.full((p, p), np.nan)
    s2 = 2 * res.cost / (n - p)  # least_squares' cost is SSR / 2
    return np.linalg.pinv(jac.T @ jac) * s2
