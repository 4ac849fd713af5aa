# Table I's robustness: is "closest to 0.5" a property of the strategy or of where the voxel
# lattice falls? The Table I cells (2 robots) again, with the voxel lattice (and so the
# occupancy cells) shifted by half a voxel along x, y and z.
# Run:  viscover experiment config/experiments/table1_offset.yaml --out results/table1_offset
#       viscover plot results/paper ... results/table1_offset
# 3 scenes x 1 team size x 4 strategies x 10 seeds = 120 headless episodes.
name: table1_offset
description: >-
  Average coverage and its deviation from 0.5 with 2 robots, every scene re-voxelised with
  grid_offset 0.5 (the piazza from its bundle's points, the BAL scenes from their files).
scenes:
  - name: piazza
    bundle: maps/piazza
    build: {grid_offset: 0.5}
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
    build: {grid_offset: 0.5}
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    build: {grid_offset: 0.5}
robots: [2]
seeds: 10
strategies:
  - name: coordinated
  - name: uncoordinated
  - name: random
  - name: random_heading
    strategy: random_heading
keep_runs:
  robots: []
  seeds: []
