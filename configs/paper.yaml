# The seed machine: Zaniuk & Gurskyi (2026), a lab vibratory finisher with a toroidal bowl
# for PA12 prosthetic finger parts. Every number of Tables 1 and 2 is here, units in the
# comments. SI units unless the key says otherwise.

machine:
  mass: 13.55                 # kg         m      oscillating part incl. the attached load (Table 2)
  inertia:                    # kg·m²             principal central moments (Table 2)
    phi: 0.14678              #            J_φ
    theta: 0.14678            #            J_θ
    psi: 0.24755              #            J_ψ
  stiffness:                  # Table 2 (eqs. 15–18); `stiffness: from_springs` computes them
    x: 47261                  # N/m        K_x
    y: 47261                  # N/m        K_y
    z: 29296                  # N/m        K_z
    phi: 1384                 # N·m/rad    K_φ
    theta: 1384               # N·m/rad    K_θ
    psi: 680                  # N·m/rad    K_ψ
  damping:                    # Table 2 (eqs. 19–20); or `damping: null` + `damping_ratio: 0.2`
    x: 325                    # N·s/m      C_x
    y: 325                    # N·s/m      C_y
    z: 256                    # N·s/m      C_z
    phi: 5                    # N·m·s/rad  C_φ
    theta: 5                  # N·m·s/rad  C_θ
    psi: 5                    # N·m·s/rad  C_ψ
  unbalance:
    mass: 0.3                 # kg         m_d    each of the two unbalances (Table 2)
    eccentricity: 0.03        # m          r_d    shaft axis to the unbalance's centre of mass
    spacing: 0.18             # m          h_d    between the unbalance planes along the shaft
    separation_deg: 90        # deg        γ      separation angle of the unbalances, [0, 360)
    moment_convention: paper  # eq. (9) as printed (reproduces Table 3); `physical` halves it
  drive:
    synchronous_speed: 150    # rad/s      ω      synchronous angular velocity (Table 2)
    rated_power: 180          # W          P      drive power (Table 2, eq. 14)
    breakdown_slip: 0.15      # -          s_m    slip at the breakdown torque (eq. 5)
    breakdown_torque_factor: 2.2  # -      M_max = 2.2·P/ω (eq. 5)
    bearing_diameter: 0.02    # m          d      (Table 2, eq. 7)
    bearing_friction: 0.004   # -          f      bearing friction coefficient (Table 2, eq. 7)
    damping: 0.001            # N·m·s/rad  c_α    drive damping coefficient (Table 2, eq. 4)
    shaft_inertia: 2.0e-3     # kg·m²      J      NOT in the paper: two half-disc unbalances
                              #                   (2 × 7.5e-4) + shaft + rotor and coupling
    tilt_reaction: false      # eq. (6) as printed: V from the bowl's x, y motion only;
                              # true adds the rocking's reaction (energy-consistent)
  springs:                    # Table 1: six identical helical springs of spring steel
    wire_diameter: 1.25e-3    # m          d      spring wire diameter
    coil_diameter: 10.0e-3    # m          D      mean coil diameter
    active_coils: 5           # -          N_c    number of active coils
    pitch: 5.45e-3            # m          t_0    spring pitch (free state)
    helix_deg: 10             # deg        τ      helix angle of the spring
    second_moment_area: 9.6e-14  # m⁴      J_s    second moment of area of the wire section
    count: 6                  # -          n_s    number of springs in the suspension
    mount_radius: 0.120       # m          R_0    radius of spring arrangement
    mount_height: 0.130       # m          Z_k    centre of mass to the lower mounting plane
    youngs_modulus: 207.0e9   # Pa         E
    shear_modulus: 80.0e9     # Pa         G
    poisson_ratio: 0.29       # -          σ
  gravity: 9.81               # m/s²              weight Q = m·g in eqs. (16)–(18)

motion:
  mode: coupled               # the machine's equations run with the DEM: the charge loads the
                              # bowl (docs/coupling.md); steady / startup: the unloaded motion
  start: steady               # the drive starts from the unloaded steady state; or rest
  startup_time: 3.0           # s          run-up from rest simulated for the time history

design:                       # targets of the design calculation, eqs. (10)–(14)
  linear_amplitude_mm: 1.0    # mm         X
  angular_amplitude_rad: 0.007  # rad      Φ
  efficiency: 0.6             # -          η, motor efficiency in eq. (14)
  damping_ratio: 0.2          # -          ξ, eqs. (19)–(20)

bowl:
  mean_radius: 0.135          # m          R_t    mean radius of the torus (Table 2)
  tube_radius: 0.05           # m                 radius of the channel
  rim_height: 0.04            # m
  center_height: 0.0          # m                 channel centre circle above the centre of mass
  resolution: {toroidal: 96, poloidal: 24}
  material: steel

media:
  fill_level: 0.5             # half the channel's 6.7 L at 0.6 packing: 17 835 grains, 5.0 kg
  radius: 0.003               # m
  material: ceramic

parts:                        # PA12 prosthetic finger parts: one of each phalanx
  - {shape: proximal_phalanx, count: 1, material: pa12}
  - {shape: middle_phalanx, count: 1, material: pa12}
  - {shape: distal_phalanx, count: 1, material: pa12}

materials:                    # density kg/m³, Young's modulus Pa (reduced, as usual in DEM)
  ceramic: {density: 2500, youngs_modulus: 5.0e7, poisson_ratio: 0.25}
  pa12:    {density: 1010, youngs_modulus: 5.0e7, poisson_ratio: 0.35}
  steel:   {density: 7800, youngs_modulus: 5.0e7, poisson_ratio: 0.30}

contacts:
  default: {restitution: 0.5, friction: 0.5, rolling_friction: 0.05, rolling_model: epsd2}

simulation:
  time_step: auto
  settle_time: 0.2            # s
  duration: 1.0               # s of vibration
  measure_from: 0.5           # s after the vibration starts
  precision: f32
  threads: 0                  # 0 = all cores
  keep_awake: auto            # keep idle cores busy while stepping when threads = usable CPUs
  sort_every: auto            # steps between spatial sorts of the grains (auto: 10 000 from 4096 grains)
  arch: cpu
  seed: 1

output:
  path: results.h5
  snapshot_interval: 0.05     # s of simulated time
  checkpoint_interval: 60     # s of wall time
  energy_map: {toroidal_bins: 72, poloidal_bins: 24}
