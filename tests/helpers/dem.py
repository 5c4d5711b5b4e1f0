"""Small DEM set-ups: a few grains, planes, a flat mesh, and Hertz theory to compare with."""

import math

import numpy as np

from vibrobowl.config import from_mapping
from vibrobowl.dem.engine import Engine
from vibrobowl.dem.materials import scenario_tables
from vibrobowl.dem.model import Model, Plane
from vibrobowl.dem.state import State
from vibrobowl.kernels import runtime, views

R = 0.003  # m
RHO = 2500.0  # kg/m³
E = 5.0e7  # Pa
NU = 0.25


def taichi_program():
    """The running Taichi program. ``runtime.init`` with other settings starts a new one and
    frees every field of the old: a model kept across tests is only good while this stays
    the same object."""
    from taichi.lang import impl

    return impl.get_runtime().prog


def tables(restitution=0.5, friction=0.5, rolling=0.0, model="none", **materials):
    sets = [
        f"contacts.default.restitution={restitution}",
        f"contacts.default.friction={friction}",
        f"contacts.default.rolling_friction={rolling}",
        f"contacts.default.rolling_model={model}",
        f"materials.ceramic={{density: {RHO}, youngs_modulus: {E}, poisson_ratio: {NU}}}",
        f"materials.steel={{density: 7800, youngs_modulus: {E}, poisson_ratio: {NU}}}",
    ]
    return scenario_tables(from_mapping({}, sets))


def engine(
    x,
    v=None,
    w=None,
    radius=R,
    planes=(),
    gravity=(0, 0, 0),
    dt=1e-6,
    precision="f64",
    threads=1,
    box=0.05,
    slots=16,
    mesh=None,
    scenario=None,
    sort_every=0,
    machine=None,
    **law,
):
    """An engine of grains at ``x`` (n, 3) m. The grains are ceramic of the module's
    constants with the law of :func:`tables` (``law``: its arguments), or, with
    ``scenario`` (a :class:`vibrobowl.config.Scenario`), its media: their material, density
    and the scenario's whole contact table. ``sort_every``: the engine's spatial sorts;
    ``machine``: the engine's (default: the bowl held)."""
    fp = runtime.init(precision=precision, threads=threads)
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n = len(x)
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    material = "ceramic" if scenario is None else scenario.media.material
    density = RHO if scenario is None else scenario.materials[material].density
    model = Model.build(
        radius,
        density,
        material,
        tables(**law) if scenario is None else scenario_tables(scenario),
        planes=planes,
        gravity=gravity,
        domain=((-box, -box, -box), (box, box, box)),
        slots=slots,
        fp=fp,
        mesh=mesh,
        mesh_material=material,
    )
    state = State(model)
    state.set(x, v if v is not None else np.zeros((n, 3)), w if w is not None else np.zeros((n, 3)))
    return Engine(model, state, dt, sort_every=sort_every, machine=machine)


FLOOR = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "ceramic")


def clump_engine(
    specs, x, q, v=None, w=None, dt=1e-5, planes=(), gravity=(0, 0, 0), threads=1, **law
):
    """An engine of the clumps ``specs`` (ClumpSpec) alone, at centres ``x`` and
    orientations ``q`` (w, x, y, z), in f64, in a 0.4 m box."""
    fp = runtime.init(precision="f64", threads=threads)
    model = Model.build(
        np.zeros(0),
        RHO,
        "ceramic",
        tables(**law),
        planes=planes,
        gravity=gravity,
        domain=((-0.2,) * 3, (0.2,) * 3),
        fp=fp,
        clumps=specs,
    )
    state = State(model)
    zeros = np.zeros((model.n, 3))
    state.set(zeros, zeros, zeros)
    state.set_clumps(x, q, v, w)
    return Engine(model, state, dt)


def box_planes(side, material="ceramic"):
    """Floor and four side walls of a box [0, side]² (open at the top)."""
    return [
        Plane((0, 0, 0), (0, 0, 1), material),
        Plane((0, 0, 0), (1, 0, 0), material),
        Plane((side, 0, 0), (-1, 0, 0), material),
        Plane((0, 0, 0), (0, 1, 0), material),
        Plane((0, side, 0), (0, -1, 0), material),
    ]


def lattice(n, side, radius=R, seed=1, jitter=0.05, z0=None):
    """n centres on a cubic lattice of pitch 2.2·r inside a box [0, side]², jittered."""
    pitch = 2.2 * radius
    per_row = int(side // pitch)
    k = np.arange(n)
    x = np.stack(
        [
            (k % per_row + 0.5) * pitch,
            (k // per_row % per_row + 0.5) * pitch,
            (k // per_row**2 + 0.5) * pitch + (z0 or 0.0),
        ],
        axis=1,
    )
    rng = np.random.default_rng(seed)
    return x + rng.uniform(-jitter * radius, jitter * radius, x.shape)


def hertz_impact(v, m_eff, r_eff, e_star):
    """Hertz theory of an elastic impact at approach speed v: (max overlap, duration)."""
    from scipy.integrate import quad

    delta_max = (15.0 * m_eff * v**2 / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4
    shape, _ = quad(lambda s: 1.0 / math.sqrt(1.0 - s**2.5), 0.0, 1.0)
    return delta_max, 2.0 * shape * delta_max / v


def damped_hertz_impact(v, m_eff, r_eff, e_star, beta):
    """The contact law's own impact in continuous time: m*·δ̈ = −4/3·E*·√R*·δ^{3/2} − γ_n·δ̇
    with the damping of kernels/contact.py, γ_n = −2·√(5/6)·β·√(2·E*·√(R*·δ)·m*) (Tsuji et
    al. 1992 as EDEM and LIGGGHTS write it; written out here, not taken from the kernel's
    tables, so that a slip there shows), from δ = 0 at approach speed v (m/s), integrated
    to round-off; β = 0 gives :func:`hertz_impact`'s duration. Returns (rebound speed ÷ v,
    duration in s)."""
    from scipy.integrate import solve_ivp

    k = 4.0 / 3.0 * e_star * math.sqrt(r_eff)
    c = -2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(2.0 * e_star * math.sqrt(r_eff) * m_eff)

    def rhs(_, y):
        d = max(y[0], 0.0)
        return [y[1], -(k * d**1.5 + c * d**0.25 * y[1]) / m_eff]

    def ends(_, y):
        return y[0]

    ends.terminal, ends.direction = True, -1
    _, t_elastic = hertz_impact(v, m_eff, r_eff, e_star)
    sol = solve_ivp(rhs, (0.0, 4 * t_elastic), [0.0, v], events=ends, rtol=1e-11, atol=1e-16)
    return -sol.y_events[0][0][1] / v, float(sol.t_events[0][0])


def collide(kind, v0, dt, radius=R, plane=FLOOR, gap=1e-6, **options):
    """A head-on impact at approach speed ``v0`` (m/s), no gravity: two grains ("pair") or
    one onto ``plane`` ("plane"), stepped by ``dt`` until the contact has begun and ended
    (``options``: :func:`engine`'s). Returns (engine, overlap in m at steps 0, 1, …)."""
    if kind == "pair":
        x = [[-radius - gap, 0, 0], [radius + gap, 0, 0]]
        v = [[v0 / 2, 0, 0], [-v0 / 2, 0, 0]]
        eng = engine(x, v, radius=radius, dt=dt, **options)
    else:
        up = np.asarray(plane.normal, dtype=float)
        x = np.asarray(plane.point, dtype=float) + (radius + gap) * up
        eng = engine([x], [-v0 * up], radius=radius, planes=[plane], dt=dt, **options)

    def overlap():
        x = views.read(eng.state.x)
        if kind == "pair":
            return 2 * radius - (x[1, 0] - x[0, 0])
        return radius - (x[0] - plane.point) @ up

    overlaps = [overlap()]
    while True:
        eng.run(1)
        overlaps.append(overlap())
        if overlaps[-1] < 0 and max(overlaps) > 0:  # the contact began and has ended
            return eng, np.array(overlaps)


def rebound(kind, eng, plane=FLOOR):
    """Separation speed after :func:`collide` (m/s): of the pair, or off the plane."""
    v = views.read(eng.state.v)
    if kind == "pair":
        return v[1, 0] - v[0, 0]
    return v[0] @ np.asarray(plane.normal, dtype=float)


def contact_duration(overlaps, dt):
    """How long a contact lasted (s), from the overlaps at each step of ``dt`` (s) of one
    impact (:func:`collide`): between the crossings of δ = 0 interpolated within their steps.
    A step's drift is a straight line (velocity Verlet moves a body at its half-step
    velocity), so the crossings are those of the computed path, not rounded to whole steps —
    at t_c/16 a step is 6 % of the contact."""
    inside = np.flatnonzero(overlaps > 0)
    i, j = inside[0], inside[-1]
    enter = i - overlaps[i] / (overlaps[i] - overlaps[i - 1])
    leave = j + overlaps[j] / (overlaps[j] - overlaps[j + 1])
    return (leave - enter) * dt


def e_star_same(e=E, nu=NU):
    return e / (2.0 * (1.0 - nu**2))


def sphere_mass(r=R):
    return RHO * 4.0 / 3.0 * math.pi * r**3


def floor_mesh(n, half=0.05):
    """The plane z = 0 over [−half, half]² as 2·n² triangles, normals up."""
    import trimesh

    xs, ys = np.meshgrid(np.linspace(-half, half, n + 1), np.linspace(-half, half, n + 1))
    verts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return trimesh.Trimesh(verts, faces, process=False)


def single_triangle_floor(half=0.05):
    """The plane z = 0 as one triangle covering [−half, half]² with room, normal up."""
    import trimesh

    big = 4 * half
    return trimesh.Trimesh(
        [[-big, -big, 0], [big * 2, -big, 0], [-big, big * 2, 0]], [[0, 1, 2]], process=False
    )


# three grains over a tessellated floor (the mesh's code) and a plane (the planes'):
# bouncing, rolling and resting on each other, so that every history and ledger is used
TRIO_X = np.array([[0.0, 0.0, 0.0035], [0.0, 0.0, 0.0096], [0.012, 0.004, 0.0045]])
TRIO_V = np.array([[0.05, 0.0, 0.0], [0.0, 0.02, -0.1], [-0.1, 0.0, -0.3]])


def trio_engine(machine=None):
    """The engine of :data:`TRIO_X` (ceramic, gravity, a plane and a floor mesh, rolling
    resistance); ``machine``: the engine's (default: the floor held)."""
    return engine(
        TRIO_X,
        v=TRIO_V,
        planes=[Plane((0.0, 0.0, -0.001), (0.0, 0.0, 1.0), "ceramic")],
        gravity=(0.0, 0.0, -9.81),
        dt=2e-6,
        mesh=floor_mesh(4),
        rolling=0.1,
        model="epsd2",
        machine=machine,
    )


def trio_run(eng, steps=4000):
    """``eng`` after ``steps`` steps: its state's fields that every contact writes, and its
    energies."""
    eng.run(steps)
    s = eng.state
    names = ("x", "v", "w", "hist_xi", "wall_xi", "dissipated")
    return {k: views.read(getattr(s, k)) for k in names} | {"energy": eng.energies()}
