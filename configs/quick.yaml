# A small, fast run of the seed machine (configs/paper.yaml's machine, bowl and materials —
# the built-in defaults): 2 000 grains and three finger parts (one of each phalanx), 1 s of
# vibration at γ = 90°, about a minute and a half on 2 cores.
#
#   vibrobowl run configs/quick.yaml --out quick.h5
#   vibrobowl run configs/quick.yaml --set machine.unbalance.separation_deg=270 --json

machine:
  unbalance: {mass: 0.3, eccentricity: 0.03, spacing: 0.18, separation_deg: 90}

motion: {mode: steady}

media:
  count: 2000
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
  path: quick.h5
