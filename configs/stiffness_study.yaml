# Which proxy to trust: the reference scene (configs/quick.yaml: 2 000 grains of 3 mm,
# the three finger parts, γ = 90°) with every material's Young's modulus at 5e6, 5e7
# (the default) and 2e8 Pa — the DEM's usual softening of the contacts, here by a factor
# of 10 down and 4 up. The time step follows (auto: a fifth of the Rayleigh time, ∝ 1/√E).
# A finishing figure worth reading does not move with the modulus; docs/maps.md has the
# result.
#
#   vibrobowl sweep configs/stiffness_study.yaml --workers 1 --out results/stiffness_study
#   vibrobowl report results/stiffness_study --out results/stiffness_study/report
#
# 9 cases (3 moduli × 3 seeds); about 20 minutes on 2 cores (the stiffest third of it).

base: quick.yaml
set:
  simulation.duration: 1.0
  simulation.measure_from: 0.4
  # the softest contacts overlap by up to about a fifth of a radius in the vibration (21 %
  # at 5e6 Pa, seed 1): allowed here, so the soft end can be compared at all
  simulation.max_overlap: 0.4
axes:
  materials.ceramic.youngs_modulus: [5.0e6, 5.0e7, 2.0e8]
  materials.pa12.youngs_modulus: [5.0e6, 5.0e7, 2.0e8]
  materials.steel.youngs_modulus: [5.0e6, 5.0e7, 2.0e8]
combine: zip
repeats: 3
