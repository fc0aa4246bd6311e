"""Circle fits of a sweep's (U_d, U_q) points (paper eq. 11, Fig. 5).

With eq. 8 in steady state (eq. 9) the response of one mode driven at V is

    U = G V / (1 + j tau dw),   tau = 2M/D,  G = N/D,  dw = w - w0

a circle through the origin with centre (G V/2, 0) and radius G V/2 (eq. 11, with the
paper's N_L in the bending formula read as N_B), so gain_m_s_per_v = diameter / V. The radius
comes from a geometric least-squares fit of eq. 11 (a circle through the origin centred on
the d axis), started from the algebraic (Kasa) fit. A general circle (free centre and radius)
is fitted as well, as a check of the model: it must pass through the origin and have its
centre on the d axis.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import least_squares

from psychoclick.errors import IdentificationError, require
from psychoclick.physics.identification.covariance import fit_covariance


@dataclass(frozen=True, kw_only=True)
class CircleFit:
    """Circle fits of the (U_d, U_q) points, all in m/s.

    algebraic_*: the Kasa fit (linear least squares on x^2 + y^2 + a x + b y + c = 0),
    the start of the geometric fits. centre_*/radius: the general circle, geometric least
    squares with free centre and radius (the model check). origin_radius: eq. 11, a circle
    through the origin centred at (r, 0), geometric least squares; its diameter is G V.
    residual_m_s: each point's distance from the eq. 11 circle (signed, outside positive).
    """

    algebraic_centre_d_m_s: float
    algebraic_centre_q_m_s: float
    algebraic_radius_m_s: float
    centre_d_m_s: float
    centre_q_m_s: float
    radius_m_s: float
    centre_d_std_m_s: float
    centre_q_std_m_s: float
    radius_std_m_s: float
    origin_offset_std_m_s: float
    origin_radius_m_s: float
    origin_radius_std_m_s: float
    residual_m_s: np.ndarray

    @property
    def origin_offset_m_s(self) -> float:
        """How far the general circle passes from the origin (0 on eq. 11)."""
        return float(math.hypot(self.centre_d_m_s, self.centre_q_m_s) - self.radius_m_s)

    @property
    def rms_residual_m_s(self) -> float:
        return float(np.sqrt(np.mean(self.residual_m_s**2)))

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k != "residual_m_s"}
        d["origin_offset_m_s"] = self.origin_offset_m_s
        d["rms_residual_m_s"] = self.rms_residual_m_s
        return d


def fit_origin_radius(x: np.ndarray, y: np.ndarray, start: float) -> tuple[float, float]:
    """Geometric least squares of eq. 11, |z - r| = r, from radius ``start`` (m/s).

    Returns (r, std r) in m/s. The bootstrap repeats this step alone, from the fitted radius.
    """
    res = least_squares(lambda p: np.hypot(x - p[0], y) - p[0], [start], method="lm")
    r = float(res.x[0])
    return r, float(np.sqrt(fit_covariance(res, x.size)[0, 0]))


def fit_circle(u_d_m_s: np.ndarray, u_q_m_s: np.ndarray) -> CircleFit:
    """Fit eq. 11 and a general circle to measured (U_d, U_q) points (class docstring).

    Raises IdentificationError when the points do not define a circle (fewer than 4,
    collinear, or all at the origin).
    """
    x = np.asarray(u_d_m_s, dtype=float)
    y = np.asarray(u_q_m_s, dtype=float)
    require(x.shape == y.shape and x.ndim == 1,
            f"'u_d_m_s' and 'u_q_m_s' must be 1-D of equal length (got {x.shape}, {y.shape})")
    if x.size < 4 or not np.all(np.isfinite(x) & np.isfinite(y)):
        raise IdentificationError(f"a circle fit needs at least 4 finite points (got {x.size})")
    # Kasa: x^2 + y^2 + a x + b y + c = 0 is linear in (a, b, c)
    a_mat = np.column_stack([x, y, np.ones_like(x)])
    sol, _, rank, _ = np.linalg.lstsq(a_mat, -(x**2 + y**2), rcond=None)
    xc0, yc0 = -sol[0] / 2, -sol[1] / 2
    r0_sq = xc0**2 + yc0**2 - sol[2]
    if rank < 3 or not r0_sq > 0:
        raise IdentificationError("the measured points do not define a circle (collinear or "
                                  "coincident): is the mode driven at all?")
    r0 = math.sqrt(r0_sq)
    gen = least_squares(lambda p: np.hypot(x - p[0], y - p[1]) - p[2], [xc0, yc0, r0],
                        method="lm")
    xc, yc, r = (float(v) for v in gen.x)
    cov = fit_covariance(gen, x.size)
    rho = math.hypot(xc, yc)
    grad = np.array([xc / rho, yc / rho, -1.0]) if rho > 0 else np.array([0.0, 0.0, -1.0])
    offset_std = float(np.sqrt(max(grad @ cov @ grad, 0.0))) if np.all(np.isfinite(cov)) else math.nan
    # eq. 11 start: the algebraic form x^2 + y^2 = 2 r x is linear in r
    denom = 2 * float(np.sum(x**2))
    start = float(np.sum(x * (x**2 + y**2)) / denom) if denom > 0 else r
    ro, ro_std = fit_origin_radius(x, y, start if start > 0 else abs(r))
    if not ro > 0:
        raise IdentificationError(f"the circle through the origin fits with radius {ro:.3g} "
                                  f"m/s <= 0: the points are not on the d > 0 side")
    residual = np.hypot(x - ro, y) - ro
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    return CircleFit(
        algebraic_centre_d_m_s=float(xc0), algebraic_centre_q_m_s=float(yc0),
        algebraic_radius_m_s=float(r0), centre_d_m_s=xc, centre_q_m_s=yc, radius_m_s=abs(r),
        centre_d_std_m_s=float(std[0]), centre_q_std_m_s=float(std[1]),
        radius_std_m_s=float(std[2]), origin_offset_std_m_s=offset_std,
        origin_radius_m_s=ro, origin_radius_std_m_s=ro_std, residual_m_s=residual,
    )
