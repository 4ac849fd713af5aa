# The paper's evaluation (SSRR 2013, section V; Fig. 4, Table I), plus coordinated_plus.
# Run:  viscover experiment config/experiments/paper.yaml --out results/paper
# Then: viscover plot results/paper results/alpha results/ablation results/table1_offset \
#         results/sensitivity_*   (figures, and results/REPORT.md)
# 3 scenes x 4 team sizes x 5 strategies x 10 seeds = 600 headless episodes.
# Paths are relative to this file's folder, else to the current folder (the repository root).
name: paper
description: >-
  Voxels observed per metre, average coverage and rotations of the coordinated, uncoordinated
  and random strategies of the paper (random as the paper words it, and random_heading, the
  random of SPEC.md), and of coordinated_plus, on two real reconstructions and the synthetic
  piazza; 1 to 4 robots; 10 repetitions (seeds 0..9) each. Every parameter is the schema
  default, the paper's setting (config/viscover.yaml: alpha 15 on the normalised reward, fov 30
  deg, 100 m battery spent by driving and turning, starts around the centre of the free space,
  odometry noise 0.2 with amcl-like closed-loop navigation); nothing is tuned per strategy
  beyond what defines it.
scenes:
  - name: piazza
    bundle: maps/piazza
    note: >-
      The embedded synthetic city square (about 100 m x 80 m, 77k points), built with the
      default scene parameters (viscover scene synth --seed 0).
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
    note: >-
      BAL Trafalgar Square, 21 cameras and 11k points. Scale from the camera height (SPEC.md):
      about 12.5 m per unit, a scene of about 74 m x 56 m, the size of the real square.
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: >-
      BAL Dubrovnik, 16 cameras and 22k points. The scale is kept automatic (SPEC.md: the
      median camera stands camera_height above the ground), the rule used for every scene,
      because no measurement of this reconstruction is at hand to calibrate it against: a
      metres_per_unit given here would be a guess, and it would change the results. The rule
      gives about 0.3 m per unit, a scene about 15 m across; the report prints what that implies
      (the 16 photographs taken within a few metres of each other, about 11 m from walls some
      6 to 8 m high: a small square or street of the old town, plausible) so that it can be
      judged. Its consequence is stated in the report: a small scene of a few hundred 1 m cells,
      which a 100 m battery crosses many times, so every strategy saturates it and voxels per
      metre there measures the distance driven more than the coordination. How well the rule
      recovers a known scale is tested on the synthetic piazza (test/test_scene_real.py).
robots: [1, 2, 3, 4]
seeds: 10
strategies:
  - name: coordinated
    note: the paper's coordinated strategy (one fused map, straight-line move cost)
  - name: uncoordinated
    note: each robot plans on its own map only
  - name: random
    note: >-
      the paper's random: a random free cell of the local grid, reached facing the direction
      of travel (move_base's path orientation, nearest principal heading)
  - name: random_heading
    note: a random free cell of the local grid and a random heading (SPEC.md's random)
  - name: coordinated_plus
    params: {move_cost: path}
    note: >-
      coordinated, with the views of the goals handed to the other robots discounted until
      they arrive (Burgard et al. 2005; rrt_exploration's assigner), and the path length on
      the occupancy grid as the move cost
params: {}
scene_build: {}
keep_runs:
  robots: [2]
  seeds: [0]
ros:
  scene: piazza
  robots: 2
  strategy: coordinated
  sim_rate: 25.0
