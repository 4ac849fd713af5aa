# Tuning alpha, as the paper did (section V-B: "the best results were obtained with alpha = 15",
# found by trial and error on all the scenarios). alpha weighs the reward against moveCost:
# it is the reward worth moving 1 m or turning 180 degrees.
# Run:  viscover experiment config/experiments/alpha.yaml --out results/alpha
#       viscover plot results/alpha
# 3 scenes x 2 team sizes x 1 strategy x 13 alphas x 10 seeds = 780 headless episodes.
# alpha = 0 is left out: with no reward a robot turns in place forever (rotation costs no
# battery), so voxels per metre is undefined.
name: alpha
description: >-
  Voxels observed per metre (and voxels observed) of the coordinated strategy against alpha,
  for 1 and 2 robots on every scene, 10 seeds each; every other parameter is the schema
  default.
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
  alpha: [0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 50.0, 100.0]
keep_runs:
  robots: []
  seeds: []
