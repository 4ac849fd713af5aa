# Where does coordinated_plus's gain come from? Its two changes to coordinated, one at a time.
# Run:  viscover experiment config/experiments/ablation.yaml --out results/ablation
#       viscover plot results/paper results/alpha results/ablation
# 3 scenes x 3 team sizes x 4 strategies x 10 seeds = 360 headless episodes.
name: ablation
description: >-
  coordinated_plus = coordinated + reservations (the views of goals handed to other robots are
  discounted until they arrive) + path-length move cost. Here each change alone beside both and
  neither, with the same seeds (so the same start poses) as paper.yaml.
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [2, 3, 4]
seeds: 10
strategies:
  - name: coordinated
  - name: coordinated_path
    strategy: coordinated
    params: {move_cost: path}
    note: path-length move cost only
  - name: reservations
    strategy: coordinated_plus
    params: {move_cost: straight}
    note: reservations only (straight-line move cost, as the paper)
  - name: coordinated_plus
    params: {move_cost: path}
    note: both
keep_runs:
  robots: []
  seeds: []
