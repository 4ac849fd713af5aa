# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: the odometry error perturbs the executed motion and the odometry reports the commanded one, with the alphas as standard deviations (odom_error_model executed, odom_alpha_reading sd: viscover's model before Stage's).
# Run:  viscover experiment config/experiments/sensitivity_executed_motion.yaml --out results/sensitivity_executed_motion
#       viscover plot results/paper ... results/sensitivity_executed_motion   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_executed_motion
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: the odometry error perturbs the executed motion and the odometry reports the commanded one, with the alphas as standard deviations (odom_error_model executed, odom_alpha_reading sd: viscover's model before Stage's).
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
params: {odom_error_model: executed, odom_alpha_reading: sd}
keep_runs:
  robots: []
  seeds: []
