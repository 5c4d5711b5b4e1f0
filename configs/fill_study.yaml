# The fill study: the machine under load and the media's circulation against how full the
# channel is — fill levels 0.1–0.8 of the seed bowl's 6.7 L channel at γ = 90° and 270°,
# coupled (the charge loads the bowl) beside one-way (the unloaded motion prescribed), on
# configs/paper.yaml (the seed machine, the three finger parts).
#
#   vibrobowl sweep configs/fill_study.yaml --workers 2 --out results/fill_study
#   vibrobowl report results/fill_study --out results/fill_study/report
#
# 24 cases (6 fills × 2 angles × 2 modes). The media are 5 mm grains (770 grains per 0.1 of
# fill: 6 164 at 0.8, 4.0 kg) so that the study runs in a quarter of an hour on 2 cores;
# with the paper's 3 mm grains (--set-able in the `set` below: media.radius: 0.003) a fill
# of 0.8 is 28 537 grains and the study takes hours.

base: paper.yaml
set:
  media.radius: 0.005
  simulation.settle_time: 0.3
  simulation.duration: 1.0
  simulation.measure_from: 0.4
axes:
  media.fill_level: [0.1, 0.2, 0.35, 0.5, 0.65, 0.8]
  machine.unbalance.separation_deg: [90, 270]
  motion.mode: [coupled, steady]
combine: product
repeats: 1
