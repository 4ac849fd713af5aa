# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: the odometry alphas read as ROS 1 amcl's original diff model did (odom_alpha_reading ros1_diff: the variance expression taken as the standard deviation).
# Run:  viscover experiment config/experiments/sensitivity_noise_ros1_diff.yaml --out results/sensitivity_noise_ros1_diff
#       viscover plot results/paper ... results/sensitivity_noise_ros1_diff   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_noise_ros1_diff
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: the odometry alphas read as ROS 1 amcl's original diff model did (odom_alpha_reading ros1_diff: the variance expression taken as the standard deviation).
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
params: {odom_alpha_reading: ros1_diff}
keep_runs:
  robots: []
  seeds: []
