# The seed machine (configs/quick.yaml's machine, media and parts) with a bowl of its own:
# flat_floor.stl, a flat floor with rounded corners and an outer wall leaning 25° outwards,
# written by make_bowls.py beside this file. Everything the run needs of the channel — the
# fill, the capacity, the circulation's radius, the wall map — is derived from the mesh
# (docs/bowls.md); the parametric bowl keys (mean_radius, tube_radius, ...) are ignored.
#
#   vibrobowl run configs/bowls/flat_floor.yaml --out flat_floor.h5 && vibrobowl report flat_floor.h5

machine:
  unbalance: {mass: 0.3, eccentricity: 0.03, spacing: 0.18, separation_deg: 270}

motion: {mode: steady}

bowl:
  mesh: flat_floor.stl                # relative to this file
  mesh_units: m
  material: steel

media:
  fill_level: 0.1             # of the channel's volume (derived from the mesh) at 0.6 packing
  radius: 0.003               # m
  material: ceramic

parts:                        # PA12 prosthetic finger parts, sphere clumps of their meshes
  - {shape: proximal_phalanx, count: 1}
  - {shape: middle_phalanx, count: 1}
  - {shape: distal_phalanx, count: 1}

simulation:
  settle_time: 0.3            # s, ends early once the bed is at rest
  duration: 1.0               # s of vibration
  measure_from: 0.4           # s after the vibration starts
  precision: f32
  threads: 0
  seed: 1

output:
  path: flat_floor.h5
