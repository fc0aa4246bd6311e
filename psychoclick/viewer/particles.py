"""The path of a surface particle over one carrier cycle, from the four (d,q) velocities.

Paper eq. 5, phasor convention of ``docs/data-format.md``: with
x(t) = X_d sin(wt) + X_q cos(wt) and displacement W = U / w, one carrier cycle at an instant
is, for theta in [0, 2 pi)::

    w_L(theta) = (U_Ld sin(theta) + U_Lq cos(theta)) / w      (x axis, in-plane motion)
    w_B(theta) = (U_Bd sin(theta) + U_Bq cos(theta)) / w      (y axis, normal motion)

The path is drawn with w_L horizontal and w_B vertical, as the particle moves on the plate.
Reversing U_Bq (the click) keeps the shape of the ellipse and reverses its sense, so the
strip is coloured by its sense (the sign of U_Lq U_Bd - U_Ld U_Bq: > 0 is counter-clockwise,
< 0 clockwise, ~0 a straight segment, e.g. bending only) and an arrow at theta = 0 shows the
direction of travel.
"""

from __future__ import annotations

import numpy as np

IDLE_FRACTION = 0.05
"""Below this fraction of the trial's largest amplitude the vibration counts as off."""


def particle_paths_um(
    u_ld: np.ndarray,
    u_lq: np.ndarray,
    u_bd: np.ndarray,
    u_bq: np.ndarray,
    omega_rad_s: float,
    segments: int,
) -> np.ndarray:
    """Closed path of a surface particle over one carrier cycle, per instant, in um.

    Returns an (m, segments + 1, 2) array of (w_L, w_B) points for theta = 2 pi j / segments,
    j = 0..segments (the last point repeats the first to close the curve); see the module
    docstring for the formula (paper eq. 5, W = U / w).
    """
    theta = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    sin, cos = np.sin(theta), np.cos(theta)
    scale = 1e6 / omega_rad_s  # velocity amplitude (m/s) -> displacement (um)
    w_l = (np.outer(u_ld, sin) + np.outer(u_lq, cos)) * scale
    w_b = (np.outer(u_bd, sin) + np.outer(u_bq, cos)) * scale
    return np.stack([w_l, w_b], axis=-1)


def rotation_sense(
    u_ld: np.ndarray, u_lq: np.ndarray, u_bd: np.ndarray, u_bq: np.ndarray
) -> np.ndarray:
    """+1 counter-clockwise, -1 clockwise, 0 straight path, in the (w_L right, w_B up) plane.

    The signed area of the path is pi (U_Lq U_Bd - U_Ld U_Bq) / w^2. A path whose area is
    below 5 % of that of the circle of the same energy is called a straight segment.
    """
    cross = u_lq * u_bd - u_ld * u_bq
    energy = 0.5 * (u_ld**2 + u_lq**2 + u_bd**2 + u_bq**2)
    sense = np.sign(cross).astype(np.int64)
    sense[np.abs(cross) <= 0.05 * energy] = 0
    return sense


def shown_sense(
    u_ld: np.ndarray, u_lq: np.ndarray, u_bd: np.ndarray, u_bq: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(sense, idle) of the paths of one trial: `rotation_sense`, set to 0 where ``idle``.

    With the vibration off the "path" is measurement noise around the origin: it gets no
    sense (and the recording draws it grey, unlabelled). ``idle`` marks the instants whose
    amplitude is below `IDLE_FRACTION` of the trial's largest.
    """
    sense = rotation_sense(u_ld, u_lq, u_bd, u_bq)
    amplitude = np.sqrt(u_ld**2 + u_lq**2 + u_bd**2 + u_bq**2)
    idle = amplitude < IDLE_FRACTION * (amplitude.max() if len(amplitude) else 0.0)
    sense[idle] = 0
    return sense, idle


def start_arrows_um(
    u_ld: np.ndarray, u_lq: np.ndarray, u_bd: np.ndarray, u_bq: np.ndarray, omega_rad_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(origins, vectors), (m, 2) each in um: the direction of travel at theta = 0.

    The path starts at (U_Lq, U_Bq) / w and d/dtheta there is (U_Ld, U_Bd) / w: half of it
    is a visible arrow that does not cover the ellipse.
    """
    scale = 1e6 / omega_rad_s
    origins = np.column_stack([u_lq, u_bq]) * scale
    vectors = 0.5 * np.column_stack([u_ld, u_bd]) * scale
    return origins, vectors
