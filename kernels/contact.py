"""The contact law: Hertz–Mindlin (no-slip) with history, Coulomb limit, rolling resistance.

One ``@ti.func``, :func:`hertz_mindlin`, serves every pair type (sphere–sphere,
sphere–wall, and later clump members): the caller supplies the contact geometry and the
relative motion, the law returns the force, the rolling torque, the updated history, the
work dissipated in the step split by mechanism, and the two wear measures of the finishing
maps (the Coulomb slip work alone, and the normal force times the sliding distance).

Forms (as EDEM and LIGGGHTS ``model hertz tangential history``):

- normal: F_n = 4/3·E*·√R*·δ^{3/2} + γ_n·δ̇, stiffness S_n = 2·E*·√(R*·δ);
- tangential: spring ξ (history, the tangential displacement) with S_t = 8·G*·√(R*·δ),
  F_t = −S_t·ξ − γ_t·v_t while S_t·|ξ| ≤ μ·|F_n|; beyond, the spring is rescaled to
  S_t·|ξ| = μ·|F_n| and F_t = −S_t·ξ (sliding, no damping) — LIGGGHTS's ``tangential
  history``;
- damping: γ = −2·√(5/6)·β·√(S·m*), β = ln e / √(ln²e + π²); the normal dashpot on the
  relative velocity predicted for the end of the step (``v_end``), γ_n at most 0.5·m*/dt;
  the tangential one, and the springs' loading, on the mid-step one;
- rolling: EPSD2 (LIGGGHTS ``rolling_friction epsd2``): a torque spring of stiffness
  k_r = S_t·R*² on the relative rolling rotation, limited by μ_r·R*·|F_n|, no damping;
  or CDT, a constant torque μ_r·R*·F_n,el against the relative rolling velocity.

Conventions: ``n`` is the unit normal pointing *towards* the body the force acts on ("a");
``v_rel`` is the velocity of a's surface at the contact relative to the partner's;
``w_rel`` = ω_a − ω_b. Returned force and torque act on a; the partner gets the opposite.

The law's inputs come in three structs: :class:`Law` (a material pair's parameters, from the
model's tables), :class:`Contact` (this step's geometry and relative motion) and
:class:`History` (what the contact carries from step to step).
"""

import math

import numpy as np
import taichi as ti

from . import real

ROLLING_NONE = 0
ROLLING_EPSD2 = 1
ROLLING_CDT = 2

# 2·√(5/6): the Hertz damping prefactor of Tsuji et al. (1992) as written by EDEM/LIGGGHTS
DAMPING_PREFACTOR = 2.0 * math.sqrt(5.0 / 6.0)
# the normal dashpot's largest γ_n·dt/m* (hertz_mindlin)
DAMPING_CAP = 0.5

# The dissipated-work vector a contact returns: one slot a mechanism, J.
WORK_NORMAL, WORK_TANGENTIAL, WORK_ROLLING = 0, 1, 2
# The wear vector the law returns (kernels/maps.py adds the impact slots): the Coulomb slip
# work |F_t|·|v_slip|·dt (a part of WORK_TANGENTIAL, without its damping and spring terms)
# and Archard's F_n·|v_t|·dt (normal force times the distance slid), J.
WEAR_SHEAR, WEAR_ARCHARD = 0, 1

# ``float`` is the run's precision (Taichi's default_fp, set by kernels/runtime.py).
vec3 = ti.types.vector(3, float)


@real.dataclass
class Law:
    """A material pair's contact-law parameters: effective moduli ``e_star``, ``g_star``
    (Pa); the damping factors ``damp_n`` = −2·√(5/6)·β·√(2·E*) and ``damp_t`` =
    −2·√(5/6)·β·√(8·G*) (:func:`damping_factors`: γ = damp·(√(R*·δ)·m*)^½, so one root gives
    both); Coulomb ``friction`` μ; ``rolling_friction`` μ_r; ``rolling_model`` (ROLLING_*)."""

    e_star: float
    g_star: float
    damp_n: float
    damp_t: float
    friction: float
    rolling_friction: float
    rolling_model: ti.i32


@real.dataclass
class Contact:
    """One contact in one step: unit normal ``n`` (towards a), overlap ``delta`` > 0 (m),
    relative velocity ``v_rel`` at mid-step (m/s; what the springs' increments and the
    tangential dashpot see), the relative velocity ``v_end`` predicted for the end of the
    step (the normal dashpot's, and the damping's work), relative angular velocity
    ``w_rel`` (rad/s), effective radius ``r_eff`` (m) and mass ``m_eff`` (kg)."""

    n: vec3
    delta: float
    v_rel: vec3
    v_end: vec3
    w_rel: vec3
    r_eff: float
    m_eff: float


@real.dataclass
class History:
    """What a contact carries between steps: tangential spring ``xi`` (m), rolling spring
    torque ``m_roll`` (N·m), tangential stiffness of the last step ``s_t`` (N/m; 0 for a new
    contact, and > 0 marks a contact open)."""

    xi: vec3
    m_roll: vec3
    s_t: float


@ti.func
def _tangent_part(vec, n):
    """``vec`` rotated into the tangent plane of ``n``, keeping its length."""
    t = vec - vec.dot(n) * n
    old, new = vec.norm_sqr(), t.norm_sqr()
    out = t
    if new > 0.0:
        out = t * ti.sqrt(old / new)  # (one root and one division, not two and one)
    return out


@ti.func
def hertz_mindlin(c: Contact, law: Law, hist: History, dt):
    """One contact ``c`` with parameters ``law`` and history ``hist`` for one step of
    ``dt`` (s).

    Returns (force on a, its tangential part, rolling torque on a, the new history,
    dissipated work [normal, tangential, rolling] in J, wear [slip work, F_n·|v_t|·dt] in
    J). The work is booked by mechanism — damping γ·v'²·dt (v' the end-of-step velocity),
    the limit force (torque) times the distance (angle) slipped, and the energy a history
    spring loses or gains when its stiffness changes with the overlap — so that kinetic +
    stored + dissipated energy is conserved up to the integrator's own error.

    The kernels run without fast math, so every square root and division is a real one:
    the slip tests compare squares, and a root or a division is taken only where its result
    is used.
    """
    n, delta, v_rel, v_end, w_rel = c.n, c.delta, c.v_rel, c.v_end, c.w_rel
    r_eff, m_eff = c.r_eff, c.m_eff
    e_star, g_star, damp_n, damp_t = law.e_star, law.g_star, law.damp_n, law.damp_t
    mu, mu_r, rolling_model = law.friction, law.rolling_friction, law.rolling_model
    xi, m_roll, s_t_old = hist.xi, hist.m_roll, hist.s_t
    sqrt_rd = ti.sqrt(r_eff * delta)
    s_n = 2.0 * e_star * sqrt_rd
    s_t = 8.0 * g_star * sqrt_rd
    root = ti.sqrt(sqrt_rd * m_eff)
    # = −2·√(5/6)·β·√(S_n·m*), at most DAMPING_CAP·m*/dt: a dashpot on the predicted
    # velocity (below) is unstable at any stiffness once γ·dt/m* reaches 1, and at 0.5 it
    # stays stable to ω·dt = 1.41 (a contact of two steps). At the default step it binds
    # only for nearly plastic, fast contacts (e = 0.01 grain on grain at 10 m/s). (1/dt is
    # the same for every contact of a launch: a product here, not a division.)
    gamma_n = ti.min(damp_n * root, DAMPING_CAP * m_eff * (1.0 / dt))
    gamma_t = damp_t * root  # = −2·√(5/6)·β·√(S_t·m*)

    vn = v_rel.dot(n)  # < 0 while approaching
    vn_end = v_end.dot(n)
    fn_elastic = (2.0 / 3.0) * s_n * delta  # = 4/3·E*·√R*·δ^{3/2}
    fn = fn_elastic - gamma_n * vn_end
    # The normal damping force F_k+1 is that of the velocity at t_k+1, predicted (v_end);
    # with the mid-step velocity it lags by dt/2, which acts as a mass lowered by γ·dt/2 and
    # shortens a damped impact by an error of first order in dt (2 % at the default dt).
    # Its work: velocity Verlet gives the bodies ½(F_k + F_k+1)·Δx, which is F_k+1 times the
    # end-of-step velocity summed over steps.
    work_n = gamma_n * vn_end * vn_end * dt

    # tangential spring: carried history turned into today's tangent plane, then loaded
    vt = v_rel - vn * n
    xi_old = _tangent_part(xi, n)
    work_t = 0.5 * (s_t_old - s_t) * xi_old.norm_sqr()  # stiffness change at fixed ξ
    xi_new = xi_old + vt * dt
    ft_max = mu * ti.abs(fn)
    xi_sqr = xi_new.norm_sqr()
    ft = -s_t * xi_new
    slip = 0.0
    if s_t * s_t * xi_sqr > ft_max * ft_max:
        # sliding (as LIGGGHTS): the spring is cut back to the Coulomb limit and carries the
        # force alone; the work is the limit force times the distance slipped this step,
        # ft_max·(|ξ| − ft_max/S_t) = ft_max·|ξ|·(1 − scale)
        xi_mag = ti.sqrt(xi_sqr)
        scale = ft_max / (s_t * xi_mag)
        ft *= scale
        xi_new *= scale
        slip = ft_max * xi_mag * (1.0 - scale)
        work_t += slip
    else:
        # the tangential dashpot keeps the mid-step velocity: the contact's tangential mass
        # is 2/7 of m* (the spheres' rotation takes the rest), so γ_t·dt over it is 3.5 times
        # the normal's, and on the predicted velocity an e = 0.01 grain hitting a rough
        # plane at 45° and 10 m/s at the default step came off with 1.33 of the rolling
        # speed and 0.28 of its spin
        ft -= gamma_t * vt
        work_t += gamma_t * vt.dot(v_end - vn_end * n) * dt

    # rolling resistance on the tangential part of the relative rotation
    wt = w_rel - w_rel.dot(n) * n
    torque = ti.Vector([0.0, 0.0, 0.0])
    m_new = ti.Vector([0.0, 0.0, 0.0])
    work_r = 0.0
    if rolling_model == ROLLING_EPSD2:
        r_sqr = r_eff * r_eff
        k_r = s_t * r_sqr
        m_old = _tangent_part(m_roll, n)
        if s_t_old > 0.0:  # stored |M|²/2k_r at fixed torque: changes with k_r
            k_old = s_t_old * r_sqr
            work_r = 0.5 * m_old.norm_sqr() * (k_r - k_old) / (k_old * k_r)
        m_new = m_old + k_r * wt * dt
        m_max = mu_r * r_eff * ti.abs(fn)
        m_sqr = m_new.norm_sqr()
        if m_sqr > m_max * m_max:  # the limit torque times the rotation slipped in this step
            m_mag = ti.sqrt(m_sqr)
            work_r += m_max * (m_mag - m_max) / k_r
            m_new *= m_max / m_mag
        torque = -m_new
    elif rolling_model == ROLLING_CDT:
        wt_sqr = wt.norm_sqr()
        if wt_sqr > 0.0:
            wt_mag = ti.sqrt(wt_sqr)
            limit = mu_r * r_eff * fn_elastic
            torque = -(limit / wt_mag) * wt
            work_r = limit * wt_mag * dt
    return (
        fn * n + ft,
        ft,
        torque,
        History(xi=xi_new, m_roll=m_new, s_t=s_t),
        ti.Vector([work_n, work_t, work_r]),
        # Archard's measure: the compressive normal force times the distance slid (the
        # relative tangential velocity's, stuck or sliding: a stuck contact's v_t is the
        # spring's loading, zero on average)
        ti.Vector([slip, ti.max(fn, 0.0) * ti.sqrt(vt.norm_sqr()) * dt]),
    )


def damping_factors(beta, e_star, g_star):
    """(damp_n, damp_t) of :func:`hertz_mindlin` from the damping β (≤ 0) and the effective
    moduli (Pa); numpy arrays or floats."""
    return (
        -DAMPING_PREFACTOR * beta * np.sqrt(2.0 * e_star),
        -DAMPING_PREFACTOR * beta * np.sqrt(8.0 * g_star),
    )


@ti.func
def released_energy(r_eff, hist: History):
    """[0, tangential, rolling] energy (J) a contact's springs still hold when it ends —
    lost with the history ``hist`` (effective radius ``r_eff``, m)."""
    out = ti.Vector([0.0, 0.5 * hist.s_t * hist.xi.norm_sqr(), 0.0])
    if hist.s_t > 0.0:
        out[2] = 0.5 * hist.m_roll.norm_sqr() / (hist.s_t * r_eff * r_eff)
    return out


@ti.func
def stored_energy(delta, r_eff, law: Law, hist: History):
    """Elastic energy held by a contact (J) of overlap ``delta`` (m) and effective radius
    ``r_eff`` (m): normal Hertz, tangential and rolling springs."""
    sqrt_rd = ti.sqrt(r_eff * delta)
    s_t = 8.0 * law.g_star * sqrt_rd
    energy = (8.0 / 15.0) * law.e_star * sqrt_rd * delta * delta + 0.5 * s_t * hist.xi.norm_sqr()
    k_r = s_t * r_eff * r_eff
    if k_r > 0.0:
        energy += 0.5 * hist.m_roll.norm_sqr() / k_r
    return energy
