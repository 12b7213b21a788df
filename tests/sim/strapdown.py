"""A plain strapdown integrator for the simulator's truth tests (planar Earth, no rotation)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def so3_exp(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues' formula for one rotation vector (rad)."""
    a = float(np.linalg.norm(phi))
    K = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
    if a < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(a) / a * K + (1 - np.cos(a)) / a**2 * (K @ K)


def integrate(
    t_s: NDArray[np.float64],
    gyro_radps: NDArray[np.float64],
    accel_mps2: NDArray[np.float64],
    R0: NDArray[np.float64],
    v0: NDArray[np.float64],
    p0: NDArray[np.float64],
    gravity_mps2: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Integrate body-FLU gyro/accel samples into ENU attitude, velocity and position.

    Second order: attitude by the mean rate over each step, velocity and position by the
    trapezoidal rule on the navigation-frame acceleration.
    """
    n = len(t_s)
    R = np.empty((n, 3, 3))
    v = np.empty((n, 3))
    p = np.empty((n, 3))
    R[0], v[0], p[0] = R0, v0, p0
    g = np.array([0.0, 0.0, -gravity_mps2])
    a_prev = R0 @ accel_mps2[0] + g
    for k in range(n - 1):
        dt = t_s[k + 1] - t_s[k]
        R[k + 1] = R[k] @ so3_exp((gyro_radps[k] + gyro_radps[k + 1]) / 2 * dt)
        a_next = R[k + 1] @ accel_mps2[k + 1] + g
        v[k + 1] = v[k] + (a_prev + a_next) / 2 * dt
        p[k + 1] = p[k] + v[k] * dt + (2 * a_prev + a_next) / 6 * dt**2
        a_prev = a_next
    return R, v, p
