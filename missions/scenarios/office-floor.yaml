# Held-out scenario (issue 10, docs/policy-evaluation.md): the world office-floor with the paper's radar
# (10x10 array), detector and look-ahead settings; T_M = round(13 x area / 100 m^2) = 75 (the paper's
# 13 steps per 100 m^2). The policy section's gamma and reward are the scenario's metric for every
# policy flown in it (sim/offline.py).
name: office-floor
description: "held-out: 24 x 24 m office floor, a corridor between two rows of three rooms with doors, target in the far room (uniform prior), 1 m cells, T_M = 75"
area: {x_min_m: 0.0, x_max_m: 24.0, y_min_m: 0.0, y_max_m: 24.0, cell_m: 1.0}
start_m: [1.0, 12.0]
altitude_m: 1.5
steps: 75
radar: {array: "10x10"}
detector: {pfa_target: 1.0e-3}
target: {prior: uniform}   # location unknown (every cell), P(present) = 0.5
policy: {name: lookahead, horizon: 4, gamma: 0.89, epsilon: false}
world: office-floor
