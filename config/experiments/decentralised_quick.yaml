# The paper's question about its next step: how much coverage does a team lose when each robot
# keeps its own map and hears only the peers its radio reaches (core/peers.py)?
# Against the central coordinated team (one controller, every view): the decentralised team
# (coordinated_plus on each robot's own map, goals shared as intents) over radio ranges 0
# (each alone), 10, 20, 50 m and unlimited, with no loss and with 30 % of the messages lost.
# Run:  viscover experiment config/experiments/decentralised_quick.yaml --out results/decentralised_quick
#       viscover plot results/decentralised_quick
# 3 scenes x 3 team sizes x 12 teams x 3 seeds = 324 headless episodes (decentralised.yaml with 3
# seeds: about 30 min on 2 cores; the whole grid takes about 4 times that).
name: decentralised_quick
description: >-
  Decentralised coverage against the central coordinated team: each robot its own map and
  planner, views and goals exchanged over a simulated radio of range 0, 10, 20, 50 m or
  unlimited, lossless or losing 30 % of the messages; 2, 4 and 8 robots; 10 seeds.
scenes:
  - name: piazza
    bundle: maps/piazza
  - name: trafalgar
    bal: ../shared/data/bal/trafalgar/problem-21-11315-pre.txt.bz2
  - name: dubrovnik
    bal: ../shared/data/bal/dubrovnik/problem-16-22106-pre.txt.bz2
    note: automatic scale, as in paper.yaml (see the reason there)
robots: [2, 4, 8]
seeds: 3
strategies:
  - name: central
    strategy: coordinated
  - name: central_plus
    strategy: coordinated_plus
  - name: peers_0m
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 0.0, radio_loss: 0.0}
  - name: peers_0m_loss30
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 0.0, radio_loss: 0.3}
  - name: peers_10m
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 10.0, radio_loss: 0.0}
  - name: peers_10m_loss30
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 10.0, radio_loss: 0.3}
  - name: peers_20m
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 20.0, radio_loss: 0.0}
  - name: peers_20m_loss30
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 20.0, radio_loss: 0.3}
  - name: peers_50m
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 50.0, radio_loss: 0.0}
  - name: peers_50m_loss30
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 50.0, radio_loss: 0.3}
  - name: peers_unlimited
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 1000000.0, radio_loss: 0.0}
  - name: peers_unlimited_loss30
    strategy: coordinated_plus
    params: {team_mode: decentralised, radio_range: 1000000.0, radio_loss: 0.3}
ros: {strategy: central}  # what --engine ros repeats (the central team; the decentralised graph
                          # is not in viscover launch yet)
keep_runs:
  robots: []
  seeds: []
