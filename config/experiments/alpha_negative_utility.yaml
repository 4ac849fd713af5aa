# Tuning alpha, as the paper did (section V-B: "the best results were obtained with alpha = 15",
# found by trial and error on all the scenarios). alpha weighs the reward against moveCost:
# "the reward that has the same value for moving 1 meter or rotating by 180 degrees". With the
# default reward_scale (view) a view of only unseen voxels is worth 1, so alpha is what such a
# view is worth in metres of travel.
# The effect of the rule for all-negative utilities (negative_utility, docs/design.md departure
# 16) on the alpha sweep: the small alphas, where it binds, under both rules.
# Run:  viscover experiment config/experiments/alpha_negative_utility.yaml --out results/alpha_negative_utility
# 3 scenes x 2 team sizes x 2 rules x 6 alphas x 5 seeds = 360 headless episodes.
# Turning costs battery (turn_energy), so every robot stops by battery even at alpha = 0; the
# goal cap max_steps (1000 by default) never binds here (the report counts how often it does).
name: alpha_negative_utility
description: >-
  The small alphas of the alpha sweep under both rules for all-negative utilities: stop (the
  default: a robot for which no move is worth it ends its run) and move (the argmax regardless,
  as before); coordinated, 1 and 2 robots on every scene, 5 seeds each.
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [1, 2]
seeds: 5
strategies:
  - name: coordinated
  - name: coordinated_move
    strategy: coordinated
    params: {negative_utility: move}
    note: the argmax regardless of its sign, as before the rule
sweep:
  alpha: [0.0, 0.3, 1.0, 3.0, 5.0, 15.0]
keep_runs:
  robots: []
  seeds: []
