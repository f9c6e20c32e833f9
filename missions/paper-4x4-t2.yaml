# The paper's look-ahead scenario (Sec. V-C; docs/model.md E.2-E.6): 4x4 array, target T2 = [10.0, 10.0] m,
# without exploration (Fig. scenarioRL_uav_3).
name: paper-4x4-t2
description: "paper scenario: 4x4 array, target T2 [10.0, 10.0], start (1, 4.5), T_M = 13, T_H = 4, gamma = 0.89, eps false"
area: {x_min_m: 0.0, x_max_m: 10.0, y_min_m: 0.0, y_max_m: 10.0, cell_m: 0.5}
start_m: [1.0, 4.5]
altitude_m: 1.5
steps: 13
radar: {array: "4x4"}
detector: {pfa_target: 1.0e-3}
belief: {explain_away: false}  # the paper's per-cell update, eqs. (21)-(23) (docs/model.md B.8)
target_m: [10.0, 10.0]
policy: {name: lookahead, horizon: 4, gamma: 0.89, epsilon: false, detection: paper}
world: worlds/paper-room-t2.yaml
