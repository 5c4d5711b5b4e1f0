"""The machine's equations of motion advanced with the DEM (``motion.mode: coupled``), and
the charge's force on the bowl (every mode).

The bowl is the seed paper's oscillating body: generalized coordinates q = [x, y, z, φ, θ, ψ]
of its centre of mass (eq. 1), m_j·q̈_j + c_j·q̇_j + k_j·q_j = F_j + Q_j (eqs. 2–3) with the
unbalances' excitation F (eqs. 8–9), and the shaft J·α̈ + c_α·α̇ + M_b + V = M_d (eqs. 4–7) —
the equations of ``vibrobowl.dynamics.model.MachineModel``, term for term — plus Q, the
generalized force of the charge's contacts on the wall: Q_xyz = F_w, Q_φθψ = Eᵀ·M_w, where
F_w and M_w are the resultant force and moment (about the centre of mass, lab frame) and
E maps the angle rates to the angular velocity (ω = E·[φ̇, θ̇, ψ̇], ``dynamics.rotation``), so
Q·q̇ = F_w·v + M_w·ω is the power the charge puts into the bowl.

Scheme, per DEM step of dt (a Strang splitting of the charge's force from the rest):

1. ``begin`` — half kick by the charge, q̇ += ½·dt·Q/m with the last step's Q; then the
   machine's own equations (suspension, excitation, drive; Q held in V only) over dt by
   the classical Runge–Kutta method; the wall's frame for the step's contacts;
2. the DEM's contacts with the wall where (1) put it give the new F_w, M_w (:func:`total`);
3. ``end`` — half kick by the new Q.

The charge's grains get ½·dt·(f_n + f_{n+1}) a step from velocity Verlet, the bowl the same
two halves: the contact impulses cancel exactly, and momentum changes only by the springs,
dampers, unbalances and gravity. The machine's own equations are integrated to fourth
order, so an empty bowl follows the ODE of ``vibrobowl motion`` (DOP853) closely.

The state (``s.bowl_q``, ``s.bowl_qd``, ``s.shaft`` = (α, α̇), ``s.bowl_wall`` = (F_w, M_w),
``s.bowl_mode``, ``s.bowl_ledger``) is part of the DEM state, so a checkpoint carries it.

Fields used: machine parameters ``p`` (:class:`Params`, a 0-d struct field), state ``s``,
workspace ``ws`` (the step's fixed-point sums of the reactions on the wall, the frame
table, the trace).
"""

import taichi as ti

from . import front_end  # noqa: F401  (Taichi's front end eased before any decoration)

vec6 = ti.types.vector(6, ti.f64)
state14 = ti.types.vector(14, ti.f64)

#: the machine's numbers, as ``MachineModel`` holds them (SI)
Params = ti.types.struct(
    mass=vec6,  # m, m, m, J_φ, J_θ, J_ψ — kg, kg·m²
    stiffness=vec6,
    damping=vec6,
    static_moment=ti.f64,  # m_d·r_d of one unbalance, kg·m
    arm=ti.f64,  # m, the moment arm of eq. (9)
    gamma=ti.f64,  # rad, separation angle
    synchronous_speed=ti.f64,  # rad/s
    max_torque=ti.f64,  # N·m, M_max of eq. (5)
    breakdown_slip=ti.f64,
    bearing_diameter=ti.f64,  # m
    bearing_friction=ti.f64,
    shaft_damping=ti.f64,  # N·m·s/rad
    shaft_inertia=ti.f64,  # kg·m²
    tilt_reaction=ti.f64,  # 1.0 or 0.0 (MachineModel.vibratory_torque)
)

# s.bowl_mode bits
MODE_FREE = 1  # the bowl moves (else held where it is, at rest)
MODE_DRIVE = 2  # the motor drives the shaft (else the shaft keeps its speed)

# s.bowl_ledger slots (J, N·s), summed from the start
LEDGER_EXCITATION = 0  # work of the unbalances' forces and moments on the bowl, ∫F·q̇ dt
LEDGER_SUSPENSION = 1  # dissipated by the suspension's dampers, ∫q̇·c·q̇ dt
LEDGER_MOTOR = 2  # work the motor delivered to the shaft, ∫M_d·α̇ dt
LEDGER_CHARGE = 3  # work the charge's contacts did on the bowl (the kicks' kinetic energy)
LEDGER_IMPULSE = 4  # 4, 5, 6: impulse of the springs, dampers and unbalances on the bowl
N_LEDGER = 7
LEDGER_NAMES = (
    "excitation",
    "suspension",
    "motor",
    "charge",
    "impulse_x",
    "impulse_y",
    "impulse_z",
)

# Units of the charge's force (N) and moment (N·m) in their fixed-point sums, 2^32 a unit:
# a resolution of 2.3e-10 (below f32's at a contact's force of 1e-2 N) and a range of
# ±2.1e9 (a whole charge weighs 1e2 N).
WALL_SCALE = 2.0**32


@ti.func
def time_step(ws: ti.template(), dt):
    """The machine's time step: the engine's dt in f64 (``ws.machine_dt``; the kernels' ``dt``
    argument has the run's precision, and an f32 dt would put the shaft off its phase by
    1e-8 a step), or 0 when the step's dt is 0 (the forces of a state, no step)."""
    h = ws.machine_dt[None]
    if dt == 0.0:
        h = 0.0
    return h


@ti.func
def rates_matrix(q):
    """E with ω = E·[φ̇, θ̇, ψ̇] for R = Rz(ψ)·Ry(θ)·Rx(φ) (``dynamics.rotation``)."""
    ct, st = ti.cos(q[4]), ti.sin(q[4])
    cp, sp = ti.cos(q[5]), ti.sin(q[5])
    return ti.Matrix([[cp * ct, -sp, 0.0], [sp * ct, cp, 0.0], [-st, 0.0, 1.0]], ti.f64)


@ti.func
def rotation(q):
    """R = Rz(ψ)·Ry(θ)·Rx(φ) of the angles q[3:6], body → lab."""
    cf, sf = ti.cos(q[3]), ti.sin(q[3])
    ct, st = ti.cos(q[4]), ti.sin(q[4])
    cp, sp = ti.cos(q[5]), ti.sin(q[5])
    return ti.Matrix(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ],
        ti.f64,
    )


@ti.func
def generalized(q, wall):
    """Q of the charge's force and moment ``wall`` = (F_w, M_w) at the pose q."""
    e = rates_matrix(q)
    m = ti.Vector([wall[3], wall[4], wall[5]], ti.f64)
    r = e.transpose() @ m
    return vec6(wall[0], wall[1], wall[2], r[0], r[1], r[2])


@ti.func
def excitation(p: ti.template(), alpha, speed):
    """Eqs. (8)–(9): [F_x, F_y, 0, M_x, M_y, 0] of the two unbalances, N and N·m."""
    pp = p[None]
    half = 0.5 * pp.gamma
    centrifugal = 2.0 * pp.static_moment * speed * speed
    f = centrifugal * ti.cos(half)
    mm = centrifugal * pp.arm * ti.sin(half)
    c, s = ti.cos(alpha + half), ti.sin(alpha + half)
    return vec6(f * c, f * s, 0.0, mm * c, mm * s, 0.0)


@ti.func
def motor_torque(p: ti.template(), speed):
    """Eq. (5), the motor's slip law, N·m."""
    pp = p[None]
    s = (pp.synchronous_speed - speed) / pp.synchronous_speed
    sm = pp.breakdown_slip
    return 2.0 * pp.max_torque * sm * s / (sm * sm + s * s)


@ti.func
def shaft_load(p: ti.template(), alpha, speed, acc):
    """c_α·α̇ + M_b + V of eq. (4) (eqs. 6–7), N·m, with the bowl's acceleration ``acc``."""
    pp = p[None]
    bearing = pp.bearing_friction * pp.static_moment * speed * ti.abs(speed)
    bearing *= 0.5 * pp.bearing_diameter
    rx, ry = pp.tilt_reaction * acc[4], -pp.tilt_reaction * acc[3]
    a1, a2 = alpha, alpha + pp.gamma
    z = pp.arm
    vib = pp.static_moment * (
        (acc[1] + z * ry) * ti.cos(a1)
        - (acc[0] + z * rx) * ti.sin(a1)
        + (acc[1] - z * ry) * ti.cos(a2)
        - (acc[0] - z * rx) * ti.sin(a2)
    )
    return pp.shaft_damping * speed + bearing + vib


@ti.func
def derivative(p: ti.template(), y, q_wall, drive):
    """dy/dt of y = [q, q̇, α, α̇] under the machine's own forces, the charge's Q held
    (it enters the bowl's acceleration that V feels, not q̈ here: the kicks apply it);
    with ``drive`` off the shaft keeps its speed. Returns (dy/dt, excitation power, damper
    power, motor power)."""
    pp = p[None]
    q = vec6(y[0], y[1], y[2], y[3], y[4], y[5])
    qd = vec6(y[6], y[7], y[8], y[9], y[10], y[11])
    alpha, speed = y[12], y[13]
    f = excitation(p, alpha, speed)
    damper = pp.damping * qd
    own = (f - damper - pp.stiffness * q) / pp.mass
    spin = ti.cast(0.0, ti.f64)
    motor = ti.cast(0.0, ti.f64)
    if drive:
        motor = motor_torque(p, speed)
        spin = (motor - shaft_load(p, alpha, speed, own + q_wall / pp.mass)) / pp.shaft_inertia
    out = state14(0.0)
    for j in ti.static(range(6)):
        out[j] = qd[j]
        out[6 + j] = own[j]
    out[12] = speed
    out[13] = spin
    return out, f.dot(qd), damper.dot(qd), motor * speed


@ti.func
def pack(s: ti.template()):
    """y = [q, q̇, α, α̇] of the state."""
    y = state14(0.0)
    for j in ti.static(range(6)):
        y[j] = s.bowl_q[None][j]
        y[6 + j] = s.bowl_qd[None][j]
    y[12] = s.shaft[None][0]
    y[13] = s.shaft[None][1]
    return y


@ti.func
def kick(p: ti.template(), s: ti.template(), half_dt, q_wall):
    """q̇ += half_dt·Q/m by the charge's generalized force ``q_wall``; its work on the bowl
    to the ledger."""
    pp = p[None]
    qd = s.bowl_qd[None]
    new = qd + half_dt * q_wall / pp.mass
    s.bowl_ledger[None][LEDGER_CHARGE] += 0.5 * (pp.mass * (new * new - qd * qd)).sum()
    s.bowl_qd[None] = new


@ti.func
def own_step(p: ti.template(), s: ti.template(), dt, q_wall):
    """The machine's own equations over dt (classical RK4), the charge's generalized force
    ``q_wall`` held in V; the works to the ledger."""
    pp = p[None]
    drive = (s.bowl_mode[None] & MODE_DRIVE) != 0
    y = pack(s)
    # the four stages in a loop, not four inlined copies of the derivative: Taichi's front
    # end walks an inlined function's source at each copy, in every fresh process. The sums
    # run in the order of k1 + 2·k2 + 2·k3 + k4 (0 + 1·k1 is k1): the same bits.
    k = state14(0.0)
    k_sum = state14(0.0)
    works = ti.Vector([0.0, 0.0, 0.0], ti.f64)  # excitation, damper, motor
    for stage in range(4):
        h = ti.cast(0.0, ti.f64)
        if stage == 1 or stage == 2:
            h = 0.5 * dt
        elif stage == 3:
            h = dt
        weight = ti.cast(1.0, ti.f64)
        if stage == 1 or stage == 2:
            weight = 2.0
        y_stage = y
        if stage > 0:
            y_stage = y + h * k
        k, e, d, mo = derivative(p, y_stage, q_wall, drive)
        k_sum += weight * k
        works += weight * ti.Vector([e, d, mo], ti.f64)
    y1 = y + dt / 6.0 * k_sum
    led = s.bowl_ledger[None]
    led[LEDGER_EXCITATION] += dt / 6.0 * works[0]
    led[LEDGER_SUSPENSION] += dt / 6.0 * works[1]
    led[LEDGER_MOTOR] += dt / 6.0 * works[2]
    for j in ti.static(range(3)):  # (the exact change of momentum the step made)
        led[LEDGER_IMPULSE + j] += pp.mass[j] * (y1[6 + j] - y[6 + j])
    s.bowl_ledger[None] = led
    s.bowl_q[None] = vec6(y1[0], y1[1], y1[2], y1[3], y1[4], y1[5])
    s.bowl_qd[None] = vec6(y1[6], y1[7], y1[8], y1[9], y1[10], y1[11])
    s.shaft[None] = ti.Vector([y1[12], y1[13]], ti.f64)


@ti.func
def write_frame(s: ti.template(), ws: ti.template(), k, qd_mid, qd_end):
    """Frame slot k from the state's pose, the mid-step velocity ``qd_mid`` (the contact
    forces') and the end-of-step one ``qd_end`` (the wall's work)."""
    q = s.bowl_q[None]
    e = rates_matrix(q)
    ws.frame_c[k] = ti.Vector([q[0], q[1], q[2]], ti.f64)
    ws.frame_R[k] = rotation(q)
    ws.frame_v[k] = ti.cast(ti.Vector([qd_mid[0], qd_mid[1], qd_mid[2]]), float)
    ws.frame_w[k] = ti.cast(e @ ti.Vector([qd_mid[3], qd_mid[4], qd_mid[5]]), float)
    ws.frame_v_end[k] = ti.cast(ti.Vector([qd_end[0], qd_end[1], qd_end[2]]), float)
    ws.frame_w_end[k] = ti.cast(e @ ti.Vector([qd_end[3], qd_end[4], qd_end[5]]), float)


@ti.func
def begin(p: ti.template(), s: ti.template(), ws: ti.template(), dt):
    """Step (1): the half kick, the machine's own step, the frame (slot 0) the step's
    contacts see. A held bowl stays where it is, at rest."""
    mid = s.bowl_qd[None]
    predicted = mid
    if (s.bowl_mode[None] & MODE_FREE) != 0:
        q_wall = generalized(s.bowl_q[None], s.bowl_wall[None])  # (the kick moves no q)
        kick(p, s, 0.5 * dt, q_wall)
        qd_kicked = s.bowl_qd[None]
        own_step(p, s, dt, q_wall)
        qd = s.bowl_qd[None]
        mid = 0.5 * (qd_kicked + qd)
        # the end velocity as the second half kick will make it with the last force
        predicted = qd + 0.5 * dt * generalized(s.bowl_q[None], s.bowl_wall[None]) / p[None].mass
    write_frame(s, ws, 0, mid, predicted)  # (one inlined copy for both branches)


@ti.func
def end(p: ti.template(), s: ti.template(), dt):
    """Step (3): the half kick by the step's new force (a held bowl does not move)."""
    if (s.bowl_mode[None] & MODE_FREE) != 0:
        kick(p, s, 0.5 * dt, generalized(s.bowl_q[None], s.bowl_wall[None]))


@ti.func
def booked(f, t, lever):
    """What a particle's contacts with the bowl's mesh, which put force f and torque t (about
    the particle's centre) on it, put on the bowl, in fixed point (``WALL_SCALE``): force −f
    and moment −(lever × f + t) about the bowl's centre of mass (``lever`` = the particle's
    centre − the centre of mass, lab), six integers. Each contact puts −f_c at its wall point
    p_c and the couple −τ_c on the bowl, and its torque on the particle is
    t_c = (p_c − x) × f_c + τ_c (the wall point is the particle's contact point): one cross
    product a particle, none a contact.

    Integer sums do not depend on the order of the additions, so the charge's total does not
    depend on the thread count (the step sums them: kernels/step.py, pass 2)."""
    force = -ti.cast(f, ti.f64)
    moment = ti.cast(lever, ti.f64).cross(force) - ti.cast(t, ti.f64)
    out = ti.Vector([0, 0, 0, 0, 0, 0], ti.i64)
    for j in ti.static(range(3)):
        out[j] = ti.cast(ti.round(force[j] * WALL_SCALE), ti.i64)
        out[3 + j] = ti.cast(ti.round(moment[j] * WALL_SCALE), ti.i64)
    return out


@ti.func
def taken(sums):
    """The charge's (F_w, M_w) on the bowl from its six fixed-point sums."""
    out = vec6(0.0)
    for j in ti.static(range(6)):
        out[j] = ti.cast(sums[j], ti.f64) / WALL_SCALE
    return out


@ti.func
def trace(s: ti.template(), ws: ti.template(), k):
    """Row k of the trace: q, q̇, α, α̇, F_w, M_w of the state."""
    q, qd, sh, w = s.bowl_q[None], s.bowl_qd[None], s.shaft[None], s.bowl_wall[None]
    row = ti.Vector([0.0] * 20, ti.f64)
    for j in ti.static(range(6)):
        row[j] = q[j]
        row[6 + j] = qd[j]
        row[14 + j] = w[j]
    row[12] = sh[0]
    row[13] = sh[1]
    ws.trace[k] = row


# what a launch of the machine's own kernel does (:func:`advance`; kernels/step.py ``advance``)
MACHINE_END = 1  # the step's end: the second half kick by the step's new charge force, the trace
MACHINE_BEGIN = 2  # the next step's begin: the half kick, the machine's own step, the frame
MACHINE_FRAME = 4  # frame slot 0 at the state's pose and velocity (a run set up or restored)


@ti.func
def advance(s: ti.template(), ws: ti.template(), dt, k, what):
    """The coupled machine's part of a step, in a kernel of its own (which a one-way engine
    never compiles: compiled into the step's kernel, the machine's code lengthened that
    kernel's compile in every mode; benchmarks/HISTORY.md). ``what``: MACHINE_END (at the
    end of step k, after the step kernel summed the charge's force: the kick and trace row
    k), MACHINE_BEGIN (of the next step: before the grains' contacts, which see the frame
    it writes), MACHINE_FRAME."""
    ti.loop_config(serialize=True)
    for _ in range(1):
        h = time_step(ws, dt)
        if what & MACHINE_END:
            end(ws.machine_p, s, h)
            trace(s, ws, k)  # (the step's end: the bowl's state at t_{n+1})
        if what & MACHINE_BEGIN:
            begin(ws.machine_p, s, ws, h)
        if what & MACHINE_FRAME:
            write_frame(s, ws, 0, s.bowl_qd[None], s.bowl_qd[None])
