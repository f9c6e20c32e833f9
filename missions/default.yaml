# The mission `make demo` flies: the paper's scenario with the 10x10 array, target T1 = (10, 0) m,
# no exploration (docs/model.md E.6). Live flights use the flight section; the simulator ignores it.
name: default
description: "paper scenario: 10x10 array, target T1 [10, 0], start (1, 4.5), T_M = 13, T_H = 4, gamma = 0.89"
area: {x_min_m: 0.0, x_max_m: 10.0, y_min_m: 0.0, y_max_m: 10.0, cell_m: 0.5}
start_m: [1.0, 4.5]
altitude_m: 1.5
steps: 13
radar: {array: "10x10"}
detector: {pfa_target: 1.0e-3}
belief: {explain_away: false}  # the paper's per-cell update, eqs. (21)-(23) (docs/model.md B.8)
target_m: [10.0, 0.0]
policy:
  name: lookahead
  horizon: 4
  gamma: 0.89
  epsilon: false
  reward: {mode: scaled, w_map: 1.0, w_d: 1.0}
  predicted: A
  detection: paper  # the paper's model: LOS on the MAP map, known target, P1 = 1 (docs/model.md D.5)
world: worlds/paper-room.yaml
flight:
  origin_ned_m: [0.0, 0.0]
  settle_tolerance_m: 0.75
  min_hop_s: 1.5
  step_timeout_s: 60
  scan_timeout_s: 5
  scan_retries: 2
  end_action: hold
  vehicle_id: uav1
  setpoint_rate_hz: 20
