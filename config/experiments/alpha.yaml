# Tuning alpha, as the paper did (section V-B: "the best results were obtained with alpha = 15",
# found by trial and error on all the scenarios). alpha weighs the reward against moveCost:
# "the reward that has the same value for moving 1 meter or rotating by 180 degrees". With the
# default reward_scale (view) a view of only unseen voxels is worth 1, so alpha is what such a
# view is worth in metres of travel.
# Run:  viscover experiment config/experiments/alpha.yaml --out results/alpha
#       viscover plot results/paper results/alpha
# 3 scenes x 2 team sizes x 1 strategy x 14 alphas x 10 seeds = 840 headless episodes.
# Turning costs battery (turn_energy), so every robot stops by battery even at alpha = 0; the
# goal cap max_steps (1000 by default) never binds here (the report counts how often it does).
name: alpha
description: >-
  Voxels observed at a fixed battery (100 m), voxels per metre and voxels per unit of energy
  of the coordinated strategy against alpha over four decades, for 1 and 2 robots on every
  scene, 10 seeds each; every other parameter is the schema default.
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [1, 2]
seeds: 10
strategies:
  - name: coordinated
sweep:
  alpha: [0.0, 0.1, 0.3, 1.0, 3.0, 5.0, 10.0, 15.0, 20.0, 30.0, 50.0, 100.0, 300.0, 1000.0]
keep_runs:
  robots: []
  seeds: []
