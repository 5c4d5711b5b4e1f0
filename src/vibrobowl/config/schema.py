"""The config schema: the sections of a scenario, their defaults and validators, and
:class:`Scenario`, typed, validated and immutable.

The key names are the contract of docs/design.md ("Config contract"); keys may be added,
none renamed. SI units throughout unless a key's name says otherwise (``separation_deg``,
``helix_deg``, ``linear_amplitude_mm``). Reading YAML and applying ``--set`` overrides
happen in :mod:`vibrobowl.config.loader`, turning validation errors into messages in
:mod:`vibrobowl.config.messages`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

# --------------------------------------------------------------------------------------
# Value types. ``strict`` keeps YAML strings and booleans from passing as numbers.
# --------------------------------------------------------------------------------------
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(gt=0, lt=1)]
PoissonRatio = Annotated[float, Field(gt=-1, lt=0.5)]
PositiveInt = Annotated[int, Field(ge=1)]
NonNegativeInt = Annotated[int, Field(ge=0)]
# Taichi takes its seed and thread count as C int32: a larger one ended in a TypeError
MAX_SEED = 2**31 - 1
MAX_THREADS = 4096


class _CrossCheck(ValueError):
    """A failed check across keys; carries the key path relative to the section it checks."""

    def __init__(self, path: str, value: Any, allowed: str):
        super().__init__(allowed)
        self.path, self.value, self.allowed = path, value, allowed


class _Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are immutable, and no
    float key takes .inf or .nan (a duration or a modulus of infinity is no scenario)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


# --------------------------------------------------------------------------------------
# machine: the oscillating system (seed paper, Tables 1 and 2)
# --------------------------------------------------------------------------------------
class Inertia(_Section):
    """Principal central moments of inertia of the oscillating part, kg·m² (Table 2)."""

    phi: Positive = 0.14678
    theta: Positive = 0.14678
    psi: Positive = 0.24755


class Stiffness(_Section):
    """Suspension stiffness per generalized coordinate: N/m (x, y, z), N·m/rad (φ, θ, ψ)."""

    x: Positive = 47261.0
    y: Positive = 47261.0
    z: Positive = 29296.0
    phi: Positive = 1384.0
    theta: Positive = 1384.0
    psi: Positive = 680.0


class Damping(_Section):
    """Viscous damping per coordinate: N·s/m (x, y, z), N·m·s/rad (φ, θ, ψ)."""

    x: NonNegative = 325.0
    y: NonNegative = 325.0
    z: NonNegative = 256.0
    phi: NonNegative = 5.0
    theta: NonNegative = 5.0
    psi: NonNegative = 5.0


class Unbalance(_Section):
    """The two unbalances on the vertical shaft (Table 2, eqs. 6–9)."""

    mass: Positive = 0.3  # kg, m_d, each unbalance
    eccentricity: Positive = 0.03  # m, r_d, shaft axis to the unbalance's centre of mass
    spacing: Positive = 0.18  # m, h_d, between the two unbalance planes along the shaft
    separation_deg: Annotated[float, Field(ge=0, lt=360)] = 90.0  # γ, deg
    # Moment arm in eq. (9): "paper" uses M = 2·m_d·r_d·α̇²·h_d·sin(γ/2) as printed (this is
    # what reproduces Table 3); "physical" uses the arm h_d/2 of two planes h_d apart, i.e.
    # half that moment, as eqs. (11)–(12) of the design calculation imply.
    moment_convention: Literal["paper", "physical"] = "paper"


class Drive(_Section):
    """Asynchronous motor and shaft (eqs. 4, 5, 7; Table 2)."""

    synchronous_speed: Positive = 150.0  # rad/s, ω
    rated_power: Positive = 180.0  # W, P
    # s_m, slip at the breakdown torque (a motor's is 0.05–0.5; below 1e-3 the slip law's
    # s_m² + s² can vanish at the synchronous speed)
    breakdown_slip: Annotated[float, Field(ge=1e-3, lt=1)] = 0.15
    breakdown_torque_factor: Positive = 2.2  # M_max = factor · P / ω (eq. 5)
    bearing_diameter: Positive = 0.02  # m, d
    bearing_friction: NonNegative = 0.004  # f, bearing friction coefficient
    damping: NonNegative = 0.001  # N·m·s/rad, c_α
    # J of eq. (4), kg·m². Not in the paper. 2.0e-3 = the two unbalances as half discs
    # (0.3 kg each, centroid 4R/3π = 30 mm → R = 70.7 mm, ½·m·R² = 7.5e-4 each) plus the
    # steel shaft (Ø20 mm × 250 mm, 3e-5) and a 180 W four-pole rotor and coupling (~4.7e-4).
    shaft_inertia: Positive = 2.0e-3
    # false: eq. (6) as printed, the shaft feels the bowl's x and y motion only (this is
    # what reproduces Table 3 best). true: the rocking acts back on the shaft too, which
    # closes the drive's energy balance; it slows the steady shaft by up to 3 % (γ = 180°).
    tilt_reaction: bool = False


class Springs(_Section):
    """Helical suspension springs (Table 1, eqs. 15–18)."""

    wire_diameter: Positive = 1.25e-3  # m, d_s
    coil_diameter: Positive = 10e-3  # m, D_c, mean coil diameter
    active_coils: Positive = 5.0  # N_c
    pitch: Positive = 5.45e-3  # m, t_0, free-state pitch
    helix_deg: Annotated[float, Field(gt=0, lt=90)] = 10.0  # τ, deg
    second_moment_area: Positive = 9.6e-14  # m⁴, J_s of the wire section (Table 1)
    count: PositiveInt = 6  # n_s
    mount_radius: Positive = 0.120  # m, R_0
    mount_height: Positive = 0.130  # m, Z_k, centre of mass to the lower mounting plane
    youngs_modulus: Positive = 207e9  # Pa, E
    shear_modulus: Positive = 80e9  # Pa, G
    poisson_ratio: PoissonRatio = 0.29  # σ


class Shaft(_Section):
    """The drive shaft, for the strength check of Table 4 (:mod:`vibrobowl.shaft`): a beam on
    two bearings, loaded by the unbalances' centrifugal forces and the drive torque. The paper
    gives a finite-element result only, no drawing: every key here is a documented choice
    (docs/dynamics.md, "Drive shaft"). Positions s along the shaft axis, m, from its lower end;
    the unbalance planes lie at unbalance_center ± machine.unbalance.spacing / 2."""

    length: Positive = 0.24  # m, lower end (s = 0) to the upper end
    coupling: NonNegative = 0.0  # m, where the motor's torque enters (flexible coupling)
    # the bearings 51 mm inside the unbalance planes (overhung unbalances): the one
    # calibrated number, chosen so that γ = 90° gives Table 4's 61.4 MPa to 0.5 %
    lower_bearing: NonNegative = 0.081  # m
    upper_bearing: NonNegative = 0.159  # m
    unbalance_center: NonNegative = 0.12  # m, midway between the two unbalance planes
    # Ø12 mm: the bore of a bearing whose mean diameter is eq. (7)'s d = 20 mm (60-series,
    # 12 × 28 mm); one diameter along the whole shaft
    diameter: Positive = 0.012  # m
    yield_strength: Positive = 180e6  # Pa, "approximately 180 MPa" (seed paper, Table 4 text)
    youngs_modulus: Positive = 200e9  # Pa, a plain carbon steel's (not in the paper)

    @model_validator(mode="after")
    def _on_the_shaft(self) -> "Shaft":
        for key in ("coupling", "lower_bearing", "upper_bearing", "unbalance_center"):
            if getattr(self, key) > self.length:
                raise _CrossCheck(
                    key,
                    getattr(self, key),
                    f"must lie on the shaft: at most length ({self.length})",
                )
        if self.lower_bearing >= self.upper_bearing:
            raise _CrossCheck(
                "lower_bearing",
                self.lower_bearing,
                f"must be below upper_bearing ({self.upper_bearing})",
            )
        return self


class Machine(_Section):
    """The oscillating system: bowl + load on six springs, driven by the unbalance shaft."""

    mass: Positive = 13.55  # kg, m, incl. the attached mass of the load
    inertia: Inertia = Inertia()
    # null or omitted: computed from ``springs`` by the reading of eqs. (15)–(18) that
    # matches Table 2 (see vibrobowl.design.spring_stiffness)
    stiffness: Stiffness | None = Stiffness()
    # give either the damping table or a damping ratio ξ (eqs. 19–20), not both
    damping: Damping | None = Damping()
    damping_ratio: Annotated[float, Field(gt=0, lt=1)] | None = None
    unbalance: Unbalance = Unbalance()
    drive: Drive = Drive()
    springs: Springs = Springs()
    shaft: Shaft = Shaft()
    gravity: Positive = 9.81  # m/s², for the weight Q in eqs. (16)–(18)

    @model_validator(mode="before")
    @classmethod
    def _stiffness_keyword(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("stiffness") == "from_springs":
            data = {**data, "stiffness": None}
        return data

    @model_validator(mode="after")
    def _one_damping_source(self) -> "Machine":
        if self.damping is not None and self.damping_ratio is not None:
            raise _CrossCheck(
                "damping_ratio",
                self.damping_ratio,
                "give either machine.damping or machine.damping_ratio, not both "
                "(set machine.damping=null to use the ratio)",
            )
        if self.damping is None and self.damping_ratio is None:
            raise _CrossCheck(
                "damping", None, "give machine.damping (a table) or machine.damping_ratio"
            )
        return self


# --------------------------------------------------------------------------------------
# motion, design
# --------------------------------------------------------------------------------------
class Motion(_Section):
    """How the bowl moves in the DEM, and the start-up time history."""

    # steady: the unloaded harmonic steady state; startup: the unloaded run-up from rest;
    # coupled: the machine's equations advanced with the DEM, the charge's contacts acting
    # on the bowl (vibrobowl.kernels.machine)
    mode: Literal["steady", "startup", "coupled"] = "steady"
    # coupled only: the drive starts from the unloaded steady state (the bowl held in its
    # pose at t = 0 while the charge settles) or from rest (the bowl free on its springs,
    # sagging under the charge, while it settles; then the run-up through resonance)
    start: Literal["steady", "rest"] = "steady"
    # s of run-up from rest that `vibrobowl motion` solves (time history, figures): the
    # paper's machine is steady within 2 s; the solve takes about 0.2 s a simulated second
    # and γ, so 600 s is two minutes an angle (and ~200 MB of dense output)
    startup_time: Annotated[float, Field(gt=0, le=600)] = 3.0
    rtol: Annotated[float, Field(gt=0, lt=1e-2)] = 1e-8  # ODE solver relative tolerance


class Design(_Section):
    """Targets of the design calculation (eqs. 10–14)."""

    linear_amplitude_mm: Positive = 1.0  # X
    angular_amplitude_rad: Positive = 0.007  # Φ
    efficiency: Annotated[float, Field(gt=0, le=1)] = 0.6  # η of the motor, eq. (14)
    damping_ratio: Annotated[float, Field(gt=0, lt=1)] = 0.2  # ξ for eqs. (19)–(20)
    # kg of media and parts riding rigidly with the bowl, added to machine.mass (which holds
    # the bowl and its attached parts without the charge; docs/dynamics.md, "Under load")
    charge_mass: NonNegative = 0.0


# --------------------------------------------------------------------------------------
# bowl, media, parts, materials, contacts
# --------------------------------------------------------------------------------------
class Resolution(_Section):
    # (the upper bounds: about 8 million faces at most, where the paper's bowl has 7 296; at
    # poloidal = 100 000 the tube's faces fell apart into none)
    toroidal: Annotated[int, Field(ge=8, le=4096)] = 96
    poloidal: Annotated[int, Field(ge=4, le=1024)] = 24


class Bowl(_Section):
    """The toroidal bowl: the lower half of a torus tube plus vertical rims."""

    mean_radius: Positive = 0.135  # m, R_t
    tube_radius: Positive = 0.05  # m
    rim_height: NonNegative = 0.04  # m
    center_height: float = 0.0  # m, channel centre circle above the centre of mass
    mesh: str | None = None  # STL/OBJ/PLY instead of the parametric bowl (whose keys it ignores)
    mesh_units: Literal["m", "mm"] = "m"
    resolution: Resolution = Resolution()
    material: str = "steel"
    central_column: bool = False  # the inner rim carried up to column_height and closed
    column_height: float = 0.08  # m, top of the central column (body frame)

    @model_validator(mode="after")
    def _tube_inside(self) -> "Bowl":
        if self.tube_radius >= self.mean_radius:
            raise _CrossCheck(
                "tube_radius",
                self.tube_radius,
                f"must be smaller than bowl.mean_radius ({self.mean_radius})",
            )
        rim_top = self.center_height + self.rim_height
        if self.mesh is None and self.central_column and self.column_height < rim_top:
            # (the column would end at the rim's top whatever was asked: not the bowl asked)
            raise _CrossCheck(
                "column_height",
                self.column_height,
                f"must not be below the inner rim's top, bowl.center_height + bowl.rim_height "
                f"({rim_top:g} m), with bowl.central_column",
            )
        return self


class RadiusRange(_Section):
    min: Positive
    max: Positive

    @model_validator(mode="after")
    def _ordered(self) -> "RadiusRange":
        if self.min > self.max:
            raise _CrossCheck("min", self.min, f"must not exceed max ({self.max})")
        return self


class Media(_Section):
    count: PositiveInt | None = 5000  # grains; or fill_level (then count defaults to none)
    fill_level: Annotated[float, Field(gt=0, le=1)] | None = None  # of the channel volume
    radius: Positive | RadiusRange = 0.003  # m, or {min, max}
    material: str = "ceramic"

    @model_validator(mode="before")
    @classmethod
    def _fill_level_without_count(cls, data):
        """A fill level given without a count: the count's default does not apply."""
        if isinstance(data, dict) and data.get("fill_level") is not None and "count" not in data:
            data = {**data, "count": None}
        return data

    @model_validator(mode="after")
    def _one_amount(self) -> "Media":
        if (self.count is None) == (self.fill_level is None):
            raise _CrossCheck(
                "count",
                self.count,
                "give exactly one of media.count and media.fill_level (set the other to null)",
            )
        return self


class SphereFill(_Section):
    """How finely a part is filled with spheres (vibrobowl.geometry.parts.sphere_fill): up
    to ``max_spheres``, stopping once the part's surface is within ``max_deviation_mm`` of
    the spheres' union."""

    max_spheres: Annotated[int, Field(ge=1, le=2000)] = 64
    max_deviation_mm: Positive = 0.4


class PartGroup(_Section):
    """Finger parts: a built-in phalanx (dimensions in mm; null = the shape's default) or
    a closed STL/OBJ/PLY mesh."""

    shape: Literal["proximal_phalanx", "middle_phalanx", "distal_phalanx"] | None = None
    mesh: str | None = None
    mesh_units: Literal["m", "mm"] = "mm"
    count: PositiveInt = 1
    material: str = "pa12"
    length_mm: Positive | None = None  # end to end
    diameter_mm: Positive | None = None  # of the shaft
    joint_diameter_mm: Positive | None = None  # of the joint heads
    tip_diameter_mm: Positive | None = None  # distal phalanx: the rounded tip
    fill: SphereFill = SphereFill()

    @model_validator(mode="after")
    def _one_source(self) -> "PartGroup":
        if (self.shape is None) == (self.mesh is None):
            raise _CrossCheck("shape", self.shape, "give exactly one of shape and mesh")
        if self.mesh is not None:
            for key in ("length_mm", "diameter_mm", "joint_diameter_mm", "tip_diameter_mm"):
                if getattr(self, key) is not None:
                    raise _CrossCheck(
                        key, getattr(self, key), "applies to a built-in shape, not to a mesh part"
                    )
        if self.tip_diameter_mm is not None and self.shape not in (None, "distal_phalanx"):
            raise _CrossCheck(
                "tip_diameter_mm",
                self.tip_diameter_mm,
                f"applies to the distal_phalanx only (a {self.shape} has no tip)",
            )
        return self


class Material(_Section):
    density: Positive  # kg/m³
    youngs_modulus: Positive  # Pa (the reduced values usual in DEM)
    poisson_ratio: PoissonRatio


class ContactProps(_Section):
    restitution: Annotated[float, Field(gt=0, le=1)] = 0.5
    friction: NonNegative = 0.5  # sliding (Coulomb)
    rolling_friction: NonNegative = 0.05
    rolling_model: Literal["epsd2", "cdt", "none"] = "epsd2"


def _default_materials() -> dict[str, Material]:
    return {
        "ceramic": Material(density=2500, youngs_modulus=5.0e7, poisson_ratio=0.25),
        "pa12": Material(density=1010, youngs_modulus=5.0e7, poisson_ratio=0.35),
        "steel": Material(density=7800, youngs_modulus=5.0e7, poisson_ratio=0.30),
    }


# --------------------------------------------------------------------------------------
# simulation, output
# --------------------------------------------------------------------------------------
class UntilSteady(_Section):
    """Keep vibrating, a block at a time, until the circulation rate and the parts' shear
    CoV of the last two blocks agree within ``tolerance`` (relative), or until
    ``max_duration`` s of vibration."""

    tolerance: Annotated[float, Field(gt=0, lt=1)] = 0.05
    max_duration: Positive = 10.0  # s of vibration at most


class Simulation(_Section):
    time_step: Positive | Literal["auto"] = "auto"  # s
    settle_time: NonNegative = 0.2  # s
    duration: Positive = 1.0  # s of vibration
    measure_from: NonNegative = 0.5  # s after the vibration starts
    # the measuring window's blocks: their spread gives the standard errors (metrics.blocks)
    blocks: Annotated[int, Field(ge=4, le=1000)] = 4
    until_steady: UntilSteady | None = None
    precision: Literal["f32", "f64"] = "f32"
    threads: Annotated[int, Field(ge=0, le=MAX_THREADS)] = 0  # 0 = all cores
    # keep the threads' cores busy at the lowest priority while the engine steps, so that
    # Taichi's workers start each parallel loop at once (vibrobowl.kernels.awake; Linux);
    # auto: only when the threads take every CPU the process may use, no cgroup CPU quota
    # applies and no other sweep case runs at once
    keep_awake: bool | Literal["auto"] = "auto"
    arch: Literal["cpu", "cuda", "vulkan", "metal", "gpu"] = "cpu"
    seed: Annotated[int, Field(ge=0, le=MAX_SEED)] = 1
    # time_step: auto = this fraction of the smallest Rayleigh time (0.1–0.4 is usual)
    rayleigh_fraction: Annotated[float, Field(gt=0, le=1)] = 0.2
    # neighbour-list skin, a fraction of the smallest grain radius (also Model.build's default,
    # vibrobowl.dem.model.SKIN): a wider skin means fewer rebuilds but longer rows; of the
    # skins timed from 0.3 to 0.7 (benchmarks/HISTORY.md), 0.5 was the fastest one checked
    # at every size. It changes the speed only, not the results.
    skin: Positive = 0.5
    # neighbour-list entries (each with its contact history) reserved per grain on average;
    # rows are stored back to back, so a grain may have more as long as the total fits
    neighbor_slots: Annotated[int, Field(ge=4, le=256)] = 16
    wall_slots: Annotated[int, Field(ge=1, le=31)] = 8  # wall contacts per grain at once
    # steps between spatial sorts of the grains in memory (vibrobowl.dem.order; 0: never):
    # neighbours near in memory keep the step's gathers in the caches; auto = every 10 000
    # steps for beds of 4096 grains or more. It changes the speed only, not the physics
    # (results differ by rounding: the sums of a grain's contacts run in another order)
    sort_every: Annotated[int, Field(ge=0, le=10**9)] | Literal["auto"] = "auto"
    # a contact overlapping more than this fraction of its smaller radius stops the run
    # (Hertz's law is for small overlaps; typical ones here are 1–5 %)
    max_overlap: Annotated[float, Field(gt=0, le=1)] = 0.2

    @model_validator(mode="after")
    def _window(self) -> "Simulation":
        if self.measure_from >= self.duration:
            raise _CrossCheck(
                "measure_from",
                self.measure_from,
                f"must be smaller than simulation.duration ({self.duration})",
            )
        if self.until_steady is not None and self.until_steady.max_duration < self.duration:
            raise _CrossCheck(
                "until_steady.max_duration",
                self.until_steady.max_duration,
                f"must be at least simulation.duration ({self.duration})",
            )
        return self

    @property
    def longest(self) -> float:
        """The longest the vibration may run, s (``until_steady.max_duration`` or the
        duration)."""
        return self.duration if self.until_steady is None else self.until_steady.max_duration


class EnergyMap(_Section):
    toroidal_bins: PositiveInt = 72
    poloidal_bins: PositiveInt = 24
    profile_bins: PositiveInt = 32  # along the channel's cross-section (the profile map)


class Output(_Section):
    path: str = "results.h5"
    snapshot_interval: Positive = 0.05  # s of simulated time
    checkpoint_interval: Positive = 60.0  # s of wall time
    energy_map: EnergyMap = EnergyMap()


# --------------------------------------------------------------------------------------
# finishing: the parts' roughness predicted from their shear power (vibrobowl.metrics
# .finishing, docs/finishing.md)
# --------------------------------------------------------------------------------------
class Coupon(_Section):
    """The calibration coupon: its Ra measured after ``hours`` of finishing, with the same
    media and compound, at a known shear power — given as a number (``shear_power_W_m2``)
    or as "the area-weighted mean shear power of part ``reference_part`` in this run" (an
    index into the run's parts, counted over the groups in order, as ``/parts/<k>``)."""

    ra_um: Positive  # Ra_T, µm, measured on the coupon after `hours`
    hours: Positive  # T, h
    shear_power_W_m2: Positive | None = None  # P_ref, W/m²
    reference_part: NonNegativeInt | None = None

    @model_validator(mode="after")
    def _one_reference(self) -> "Coupon":
        if (self.shear_power_W_m2 is None) == (self.reference_part is None):
            raise _CrossCheck(
                "shear_power_W_m2",
                self.shear_power_W_m2,
                "give exactly one of finishing.coupon.shear_power_W_m2 and "
                "finishing.coupon.reference_part (set the other to null)",
            )
        return self


class Finishing(_Section):
    """The finishing estimate: Ra(t) = Ra∞ + (Ra0 − Ra∞)·exp(−t·P / (P_ref·τ_ref)) per part
    face, P the face's shear power in the run and τ_ref the coupon's time constant."""

    initial_ra_um: Positive  # Ra0, µm, as printed
    plateau_ra_um: NonNegative  # Ra∞, µm, where long finishing levels off
    coupon: Coupon
    target_ra_um: Positive  # µm, the finish wanted
    after_hours: Positive  # h: the per-face map of Ra after this long
    # the share of a part's area that must reach target_ra_um for it to count as finished
    area_fraction: Annotated[float, Field(gt=0, le=1)] = 0.9

    @model_validator(mode="after")
    def _ordered(self) -> "Finishing":
        ra0, ra_inf = self.initial_ra_um, self.plateau_ra_um
        if not ra0 > self.coupon.ra_um > ra_inf:
            raise _CrossCheck(
                "coupon.ra_um",
                self.coupon.ra_um,
                f"must lie strictly between finishing.plateau_ra_um ({ra_inf}) and "
                f"finishing.initial_ra_um ({ra0})",
            )
        if not ra0 > self.target_ra_um > ra_inf:
            raise _CrossCheck(
                "target_ra_um",
                self.target_ra_um,
                f"must lie strictly between finishing.plateau_ra_um ({ra_inf}) and "
                f"finishing.initial_ra_um ({ra0})",
            )
        return self


# --------------------------------------------------------------------------------------
# the scenario
# --------------------------------------------------------------------------------------
class Scenario(_Section):
    """One validated, immutable scenario. Build it with :func:`load` or :func:`from_mapping`."""

    machine: Machine = Machine()
    motion: Motion = Motion()
    design: Design = Design()
    bowl: Bowl = Bowl()
    media: Media = Media()
    parts: tuple[PartGroup, ...] = ()
    materials: dict[str, Material] = Field(default_factory=_default_materials)
    contacts: dict[str, ContactProps] = Field(default_factory=lambda: {"default": ContactProps()})
    simulation: Simulation = Simulation()
    output: Output = Output()
    finishing: Finishing | None = None  # absent: no finishing estimate

    @model_validator(mode="before")
    @classmethod
    def _lists_as_tuples(cls, data: Any) -> Any:
        # YAML gives lists; strict mode wants the tuple that keeps the scenario immutable
        if isinstance(data, dict) and isinstance(data.get("parts"), list):
            data = {**data, "parts": tuple(data["parts"])}
        return data

    @model_validator(mode="after")
    def _references(self) -> "Scenario":
        known = sorted(self.materials)
        uses = [("bowl.material", self.bowl.material), ("media.material", self.media.material)]
        uses += [(f"parts.{i}.material", p.material) for i, p in enumerate(self.parts)]
        for path, name in uses:
            if name not in self.materials:
                raise _CrossCheck(path, name, f"must name a material in materials: {known}")
        if self.finishing is not None:
            total = sum(g.count for g in self.parts)
            if total == 0:
                raise _CrossCheck(
                    "finishing",
                    self.finishing.model_dump(),
                    "estimates the parts' finish, but the scenario has no parts (add parts "
                    "or remove finishing)",
                )
            k = self.finishing.coupon.reference_part
            if k is not None and k >= total:
                raise _CrossCheck(
                    "finishing.coupon.reference_part",
                    k,
                    f"must index one of the run's {total} parts (0 to {total - 1}, counted "
                    "over the parts groups in order)",
                )
        if "default" not in self.contacts:
            raise _CrossCheck("contacts", sorted(self.contacts), "must have a 'default' entry")
        for key in self.contacts:
            if key == "default":
                continue
            pair = key.split("-")
            if len(pair) != 2 or any(p not in self.materials for p in pair):
                raise _CrossCheck(
                    f"contacts.{key}",
                    key,
                    f"must be 'default' or 'a-b' with a and b in materials: {known}",
                )
        return self

    def contact(self, a: str, b: str) -> ContactProps:
        """Contact properties of the material pair (a, b), falling back to ``default``."""
        return (
            self.contacts.get(f"{a}-{b}")
            or self.contacts.get(f"{b}-{a}")
            or self.contacts["default"]
        )

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as plain data (every default filled in)."""
        return self.model_dump(mode="json")

    def to_yaml(self) -> str:
        """The resolved scenario as YAML; loading it gives an equal scenario."""
        from .loader import dump_yaml  # (the loader imports this module)

        return dump_yaml(self.to_dict())
