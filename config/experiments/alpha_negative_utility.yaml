# Tuning alpha, as the paper did (section V-B: "the best results were obtained with alpha = 15",
# found by trial and error on all the scenarios). alpha weighs the reward against moveCost:
# "the reward that has the same value for moving 1 meter or rotating by 180 degrees". With the
# default reward_scale (view) a view of only unseen voxels is worth 1, so alpha is what such a
# view is worth in metres of travel.
# The effect of the rule for all-negative utilities (negative_utility, docs/design.md departure
# 16) on the alpha sweep: the small alphas, where it binds, under the three rules.
# Run:  viscover experiment config/experiments/alpha_negative_utility.yaml --out results/alpha_negative_utility
# 3 scenes x 2 team sizes x 3 rules x 6 alphas x 5 seeds = 540 headless episodes.
# Turning costs battery (turn_energy), so every robot stops by battery even at alpha = 0; the
# goal cap max_steps (1000 by default) never binds here (the report counts how often it does).
name: alpha_negative_utility
description: >-
  The small alphas of the alpha sweep under the three rules for all-negative utilities: move
  (the default: the argmax regardless), stop (a robot for which nothing on the map is worth a
  move ends its run) and reward (it drives to the richest candidate instead); coordinated, 1 and
  2 robots on every scene, 5 seeds each.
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
    note: negative_utility move (the default), the argmax regardless of its sign
  - name: coordinated_stop
    strategy: coordinated
    params: {negative_utility: stop}
    note: weigh the whole map, else stop (no_gain)
  - name: coordinated_reward
    strategy: coordinated
    params: {negative_utility: reward}
    note: weigh the whole map, else the candidate of the most reward
sweep:
  alpha: [0.0, 0.3, 1.0, 3.0, 5.0, 15.0]
keep_runs:
  robots: []
  seeds: []
