# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: the odometry alphas read as standard-deviation factors (odom_alpha_reading sd: sd = 0.2 per unit of motion, viscover's reading before Stage's model).
# Run:  viscover experiment config/experiments/sensitivity_noise_sd.yaml --out results/sensitivity_noise_sd
#       viscover plot results/paper ... results/sensitivity_noise_sd   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_noise_sd
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: the odometry alphas read as standard-deviation factors (odom_alpha_reading sd: sd = 0.2 per unit of motion, viscover's reading before Stage's model).
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [2, 4]
seeds: 10
strategies:
  - name: coordinated
  - name: uncoordinated
  - name: random
  - name: random_heading
    strategy: random_heading
params: {odom_alpha_reading: sd}
keep_runs:
  robots: []
  seeds: []
