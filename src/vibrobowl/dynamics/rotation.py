"""Rotation of the bowl body: R = Rz(ψ)·Ry(θ)·Rx(φ), the seed paper's elementary rotations.

Angles in rad. Functions are vectorized: leading dimensions of the inputs are kept.
"""

from __future__ import annotations

import numpy as np


def rotation_matrix(angles: np.ndarray) -> np.ndarray:
    """R = Rz(ψ)·Ry(θ)·Rx(φ) for ``angles[..., :] = (φ, θ, ψ)``; shape (..., 3, 3).

    Maps body-frame vectors to the lab frame: r_lab = R · r_body (eq. 21).
    """
    a = np.asarray(angles, dtype=float)
    cf, sf = np.cos(a[..., 0]), np.sin(a[..., 0])
    ct, st = np.cos(a[..., 1]), np.sin(a[..., 1])
    cp, sp = np.cos(a[..., 2]), np.sin(a[..., 2])
    r = np.empty(a.shape[:-1] + (3, 3))
    r[..., 0, 0] = cp * ct
    r[..., 0, 1] = cp * st * sf - sp * cf
    r[..., 0, 2] = cp * st * cf + sp * sf
    r[..., 1, 0] = sp * ct
    r[..., 1, 1] = sp * st * sf + cp * cf
    r[..., 1, 2] = sp * st * cf - cp * sf
    r[..., 2, 0] = -st
    r[..., 2, 1] = ct * sf
    r[..., 2, 2] = ct * cf
    return r


def angular_velocity(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Lab-frame angular velocity (rad/s) of R = Rz(ψ)·Ry(θ)·Rx(φ); shape (..., 3).

    ω = ψ̇·e_z + θ̇·Rz(ψ)·e_y + φ̇·Rz(ψ)·Ry(θ)·e_x, so that Ṙ·Rᵀ = [ω]×.
    """
    a = np.asarray(angles, dtype=float)
    d = np.asarray(rates, dtype=float)
    ct, st = np.cos(a[..., 1]), np.sin(a[..., 1])
    cp, sp = np.cos(a[..., 2]), np.sin(a[..., 2])
    fd, td, pd = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([fd * cp * ct - td * sp, fd * sp * ct + td * cp, pd - fd * st], axis=-1)
