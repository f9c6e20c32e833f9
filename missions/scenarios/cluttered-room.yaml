# Held-out scenario (issue 10, docs/policy-evaluation.md): the world cluttered-room with the paper's radar
# (10x10 array), detector and look-ahead settings; T_M = round(13 x area / 100 m^2) = 19 (the paper's
# 13 steps per 100 m^2). The policy section's gamma and reward are the scenario's metric for every
# policy flown in it (sim/offline.py).
name: cluttered-room
description: "held-out: 12 x 12 m room with ten small objects, target in the far corner, T_M = 19 (known target location)"
area: {x_min_m: 0.0, x_max_m: 12.0, y_min_m: 0.0, y_max_m: 12.0, cell_m: 0.5}
start_m: [1.0, 1.0]
altitude_m: 1.5
steps: 19
radar: {array: "10x10"}
detector: {pfa_target: 1.0e-3}
target_m: [11.0, 11.0]
policy: {name: lookahead, horizon: 4, gamma: 0.89, epsilon: false}
world: cluttered-room
