# The γ study: circulation direction and finishing uniformity against the unbalances'
# separation angle — the paper's six angles of Table 3 (0, 20, 90, 120, 180, 270°) plus a
# 30° grid, on configs/quick.yaml (2 000 grains, three finger parts), two seeds each.
#
#   vibrobowl sweep configs/sweep_gamma.yaml --workers 2 --out results/sweep_gamma
#   vibrobowl report results/sweep_gamma --out results/sweep_gamma/report
#
# 26 cases (13 angles × 2 seeds).

base: quick.yaml
set: {simulation.duration: 1.0, simulation.measure_from: 0.4}
axes:
  machine.unbalance.separation_deg: [0, 20, 30, 60, 90, 120, 150, 180, 210, 240, 270, 300, 330]
combine: product
repeats: 2
