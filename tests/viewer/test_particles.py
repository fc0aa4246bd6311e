"""The surface particle's path over one carrier cycle (psychoclick.viewer.particles)."""

from __future__ import annotations

import numpy as np

from psychoclick.viewer.particles import (
    particle_paths_um,
    rotation_sense,
    shown_sense,
    start_arrows_um,
)

DRIVE_HZ = 34_200.0


def test_particle_path_is_the_phasor_ellipse_and_reverses() -> None:
    omega = 2 * np.pi * DRIVE_HZ
    u = 0.3
    zero, one = np.zeros(1), np.ones(1)
    path = particle_paths_um(u * one, zero, zero, u * one, omega, 64)[0]  # U_Ld = U_Bq = U
    assert path.shape == (65, 2)
    np.testing.assert_allclose(path[0], path[-1], atol=1e-12)  # closed
    np.testing.assert_allclose(np.hypot(path[:, 0], path[:, 1]), u / omega * 1e6)  # 1.4 um circle
    np.testing.assert_allclose(path[0], [0.0, u / omega * 1e6])  # theta = 0: w_B = U_Bq / w
    assert rotation_sense(u * one, zero, zero, u * one).tolist() == [-1]
    assert rotation_sense(u * one, zero, zero, -u * one).tolist() == [1]  # the click
    assert rotation_sense(zero, zero, zero, u * one).tolist() == [0]  # bending only: a line


def test_start_arrow_is_the_path_start_and_its_direction() -> None:
    omega = 2 * np.pi * DRIVE_HZ
    u_ld, u_lq, u_bd, u_bq = (np.asarray([x]) for x in (0.3, 0.1, -0.05, 0.2))
    path = particle_paths_um(u_ld, u_lq, u_bd, u_bq, omega, 4096)[0]
    origins, vectors = start_arrows_um(u_ld, u_lq, u_bd, u_bq, omega)
    np.testing.assert_allclose(origins[0], path[0])
    # Half of d/dtheta at theta = 0: the central difference of the closed path, halved.
    dtheta = 2 * np.pi / 4096
    np.testing.assert_allclose(vectors[0], 0.5 * (path[1] - path[-2]) / (2 * dtheta), rtol=1e-6)


def test_idle_instants_have_no_sense() -> None:
    """Below 5 % of the trial's largest amplitude the vibration is off: sense 0."""
    u_ld = np.asarray([0.3, 0.01, 0.0])
    u_bq = np.asarray([0.3, 0.01, 0.0])
    zero = np.zeros(3)
    sense, idle = shown_sense(u_ld, zero, zero, u_bq)
    assert idle.tolist() == [False, True, True]
    assert sense.tolist() == [-1, 0, 0]
    assert rotation_sense(u_ld, zero, zero, u_bq).tolist() == [-1, -1, 0]
