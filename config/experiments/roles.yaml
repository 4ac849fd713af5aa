# The paper's other future direction: "cooperative strategies driving robots under different
# tasks such as one maximizing 3D reconstruction quality and the other maximizing area
# coverage". A mixed team (robots in turn area, quality: core/fusion.py's roles) against the
# homogeneous teams, in both team modes: central (coordinated_plus, one map) and decentralised
# (coordinated_plus on each robot's own map, a 50 m lossless radio).
# Run:  viscover experiment config/experiments/roles.yaml --out results/roles
#       viscover plot results/roles
# 3 scenes x 2 team sizes x 6 teams x 5 seeds = 180 headless episodes.
name: roles
description: >-
  Mixed roles against homogeneous teams: every robot area (eq. 13's gain, the paper's), every
  robot quality (the coverage of voxels already seen only), or in turn area and quality; in
  the central team and in a decentralised team with a 50 m radio; 2 and 4 robots; 5 seeds.
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [2, 4]
seeds: 5
strategies:
  - name: central_area
    strategy: coordinated_plus
    params: {roles: 'area'}
  - name: central_quality
    strategy: coordinated_plus
    params: {roles: 'quality'}
  - name: central_mixed
    strategy: coordinated_plus
    params: {roles: 'area,quality'}
  - name: peers_area
    strategy: coordinated_plus
    params: {roles: 'area', team_mode: decentralised, radio_range: 50.0}
  - name: peers_quality
    strategy: coordinated_plus
    params: {roles: 'quality', team_mode: decentralised, radio_range: 50.0}
  - name: peers_mixed
    strategy: coordinated_plus
    params: {roles: 'area,quality', team_mode: decentralised, radio_range: 50.0}
ros: {strategy: central_area}  # what --engine ros repeats
keep_runs:
  robots: []
  seeds: []
