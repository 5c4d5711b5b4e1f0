"""The bowl's motion as the DEM consumes it: pose, velocity and angular velocity at any t.

Two kinds, one interface (:class:`BowlMotion`):

- :class:`HarmonicMotion`: the steady state, each coordinate q_j(t) = a_j·cos(Ω·t + p_j)
  at the steady shaft speed Ω (shaft angle α = Ω·t);
- :class:`StartupMotion`: the run-up from rest, from the ODE solution's dense output;
- :class:`HeldMotion`: the bowl held still in one pose (at rest, or where another motion
  is at some time — the DEM settles the media in the pose the vibration starts from).

Lab frame: at rest the bowl's body frame coincides with it; z up. SI units.
"""

from __future__ import annotations

import math

import numpy as np

from .rotation import angular_velocity, rotation_matrix


class BowlMotion:
    """Rigid-body motion of the bowl; subclasses give :meth:`coordinates`."""

    #: shaft speed (rad/s) of the steady state the motion is or tends to
    shaft_speed: float
    #: whether the pose is the same at every time (the engine then fills its frame table
    #: once, not at every block of steps)
    still: bool = False

    def coordinates(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at time(s) t: shapes (..., 6), q = [x, y, z, φ, θ, ψ] in m and rad."""
        raise NotImplementedError

    def shaft(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(shaft angle α rad, speed α̇ rad/s) at time(s) t."""
        t = np.asarray(t, dtype=float)
        return np.zeros_like(t), np.zeros_like(t)

    def pose(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(position of the centre of mass (..., 3) in m, rotation matrix (..., 3, 3))."""
        q, _ = self.coordinates(t)
        return q[..., :3], rotation_matrix(q[..., 3:])

    def velocity(self, t) -> np.ndarray:
        """Velocity of the centre of mass, m/s, lab frame, shape (..., 3)."""
        return self.coordinates(t)[1][..., :3]

    def angular_velocity(self, t) -> np.ndarray:
        """Angular velocity, rad/s, lab frame, shape (..., 3)."""
        q, qd = self.coordinates(t)
        return angular_velocity(q[..., 3:], qd[..., 3:])

    def frames(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Everything a moving wall needs at time(s) t, from one evaluation: (position of
        the centre of mass (..., 3) m, rotation (..., 3, 3), velocity of the centre of mass
        (..., 3) m/s, angular velocity (..., 3) rad/s), lab frame."""
        q, qd = self.coordinates(t)
        return (
            q[..., :3],
            rotation_matrix(q[..., 3:]),
            qd[..., :3],
            angular_velocity(q[..., 3:], qd[..., 3:]),
        )

    def point(self, t, r_body) -> np.ndarray:
        """Lab position of a body-fixed point (eq. 21): r_p = r_CM + R·r_body; (..., 3)."""
        cm, rot = self.pose(t)
        return cm + rot @ np.asarray(r_body, dtype=float)

    def point_velocity(self, t, r_body) -> np.ndarray:
        """Lab velocity of a body-fixed point: v_CM + ω × (R·r_body), m/s; (..., 3)."""
        q, qd = self.coordinates(t)
        arm = rotation_matrix(q[..., 3:]) @ np.asarray(r_body, dtype=float)
        return qd[..., :3] + np.cross(angular_velocity(q[..., 3:], qd[..., 3:]), arm)


class HarmonicMotion(BowlMotion):
    """Steady state: q_j(t) = amplitude_j·cos(shaft_speed·t + phase_j).

    ``amplitude`` (6,) in m and rad, ``phase`` (6,) in rad, ``shaft_speed`` Ω in rad/s.
    The shaft angle is α(t) = Ω·t: at t = 0 the upper unbalance points along +x.
    """

    def __init__(self, amplitude, phase, shaft_speed: float):
        self.amplitude = np.asarray(amplitude, dtype=float).reshape(6)
        self.phase = np.asarray(phase, dtype=float).reshape(6)
        self.shaft_speed = float(shaft_speed)

    @property
    def period(self) -> float:
        """One shaft revolution, s."""
        return 2.0 * math.pi / self.shaft_speed

    def coordinates(self, t):
        arg = self.shaft_speed * np.asarray(t, dtype=float)[..., None] + self.phase
        return (self.amplitude * np.cos(arg), -self.shaft_speed * self.amplitude * np.sin(arg))

    def shaft(self, t):
        t = np.asarray(t, dtype=float)
        return self.shaft_speed * t, np.full_like(t, self.shaft_speed)

    def complex_amplitude(self) -> np.ndarray:
        """Q_j with q_j(t) = Re(Q_j·e^{iΩt}), shape (6,)."""
        return self.amplitude * np.exp(1j * self.phase)


class StartupMotion(BowlMotion):
    """The run-up from rest, from a dense ODE solution of y = [q, q̇, α, α̇] on [0, t_end]."""

    def __init__(self, dense, t_end: float, shaft_speed: float):
        self._dense = dense
        self.t_end = float(t_end)
        self.shaft_speed = float(shaft_speed)

    def state(self, t) -> np.ndarray:
        """The full state y(t), shape (..., 14)."""
        t = np.asarray(t, dtype=float)
        if np.any(t < 0) or np.any(t > self.t_end * (1 + 1e-12)):
            raise ValueError(
                f"t outside the solved start-up [0, {self.t_end}] s (raise motion.startup_time)"
            )
        return np.moveaxis(self._dense(t.ravel()), 0, -1).reshape(t.shape + (14,))

    def coordinates(self, t):
        y = self.state(t)
        return y[..., :6], y[..., 6:12]

    def shaft(self, t):
        y = self.state(t)
        return y[..., 12], y[..., 13]


class HeldMotion(BowlMotion):
    """The bowl held still in pose ``q`` = [x, y, z, φ, θ, ψ] (m, rad; default: at rest)."""

    still = True

    def __init__(self, q=None, shaft_speed: float = 0.0):
        self.q = np.zeros(6) if q is None else np.asarray(q, dtype=float).reshape(6)
        self.shaft_speed = float(shaft_speed)

    @classmethod
    def at(cls, motion: BowlMotion, t: float) -> "HeldMotion":
        """Held where ``motion`` is at time ``t`` (s), with no velocity."""
        q, _ = motion.coordinates(float(t))
        return cls(q, motion.shaft_speed)

    def coordinates(self, t):
        shape = np.shape(t) + (6,)
        return np.broadcast_to(self.q, shape).copy(), np.zeros(shape)
