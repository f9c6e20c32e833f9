# Held-out scenario (issue 10, docs/policy-evaluation.md): the world corridor with the paper's radar
# (10x10 array), detector and look-ahead settings; T_M = round(13 x area / 100 m^2) = 21 (the paper's
# 13 steps per 100 m^2). The policy section's gamma and reward are the scenario's metric for every
# policy flown in it (sim/offline.py).
name: corridor
description: "held-out: corridor with a side room behind a door, target in the room (region prior over the room), 20 x 8 m, T_M = 21"
area: {x_min_m: 0.0, x_max_m: 20.0, y_min_m: 0.0, y_max_m: 8.0, cell_m: 0.5}
start_m: [1.0, 3.0]
altitude_m: 1.5
steps: 21
radar: {array: "10x10"}
detector: {pfa_target: 1.0e-3}
target: {prior: region, x_m: [8.0, 20.0], y_m: [5.5, 8.0]}   # "somewhere in the side room", P(present) = 0.5
policy: {name: lookahead, horizon: 4, gamma: 0.89, epsilon: false}
world: corridor
