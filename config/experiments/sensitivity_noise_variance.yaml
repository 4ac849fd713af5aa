# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: odometry noise 0.447 = sqrt(0.2): the paper's 0.2 read as amcl reads its alphas, as variances.
# Run:  viscover experiment config/experiments/sensitivity_noise_variance.yaml --out results/sensitivity_noise_variance
#       viscover plot results/paper ... results/sensitivity_noise_variance   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_noise_variance
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: odometry noise 0.447 = sqrt(0.2): the paper's 0.2 read as amcl reads its alphas, as variances.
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
params: {odom_alpha1: 0.447, odom_alpha2: 0.447, odom_alpha3: 0.447, odom_alpha4: 0.447}
keep_runs:
  robots: []
  seeds: []
