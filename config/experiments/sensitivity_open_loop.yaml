# Sensitivity of the paper's verdicts: the paper grid (results/paper) with one setting changed.
# Setting: the paper's noise 0.2 without closed loop: turn, drive, turn per route leg (the motion before issue 8).
# Run:  viscover experiment config/experiments/sensitivity_open_loop.yaml --out results/sensitivity_open_loop
#       viscover plot results/paper ... results/sensitivity_open_loop   (a row of REPORT.md's sensitivity table)
# 3 scenes x 2 team sizes x 4 strategies x 10 seeds = 240 headless episodes.
name: sensitivity_open_loop
description: >-
  The paper's grid for the verdicts (coordinated, uncoordinated, random, random_heading; 2 and
  4 robots; 10 seeds) with one setting changed from the default: the paper's noise 0.2 without closed loop: turn, drive, turn per route leg (the motion before issue 8).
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
params: {localisation: open_loop}
keep_runs:
  robots: []
  seeds: []
