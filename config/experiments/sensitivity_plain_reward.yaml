# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: the plain reward of eq. 12 (reward_scale voxels; alpha 15 then weighs a new view as about 11,000 m).
# Run:  viscover experiment config/experiments/sensitivity_plain_reward.yaml --out results/sensitivity_plain_reward
#       viscover plot results/paper ... results/sensitivity_plain_reward   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_plain_reward
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: the plain reward of eq. 12 (reward_scale voxels; alpha 15 then weighs a new view as about 11,000 m).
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
params: {reward_scale: voxels}
keep_runs:
  robots: []
  seeds: []
