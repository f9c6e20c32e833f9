# The default mission with an exact step rule, for the live == offline tests: with the bundled vehicle's
# noise off (`--noise 0`) it comes to rest on the lattice point (within 0.05 m, inside the radar plugin's
# 0.10 m snap radius), so every scan is taken exactly where the offline simulator takes it.
name: default-exact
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
  detection: paper
world: ../../missions/worlds/paper-room.yaml
flight:
  origin_ned_m: [0.0, 0.0]
  settle_tolerance_m: 0.05
  min_hop_s: 1.5
  step_timeout_s: 60
  scan_timeout_s: 5
  scan_retries: 2
  end_action: hold
  vehicle_id: uav1
  setpoint_rate_hz: 20
