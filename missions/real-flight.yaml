# An example mission for a real indoor flight on PX4 (edit before flying; see docs/interfaces.md,
# "Flying a real PX4"). No `world:`: a real flight has no ground truth, the radar is the only sensor.
name: real-flight
description: "indoor survey of a 6 m x 6 m room, 10x10 array, target hypothesis at (5, 5) m"
area: {x_min_m: 0.0, x_max_m: 6.0, y_min_m: 0.0, y_max_m: 6.0, cell_m: 0.5}
start_m: [1.0, 1.0]        # where the vehicle stands at take-off, in the grid frame
altitude_m: 1.2            # above the take-off point
steps: 20
radar: {array: "10x10"}
detector: {pfa_target: 1.0e-3}
target_m: [5.0, 5.0]
policy:
  name: lookahead
  horizon: 4
  gamma: 0.89
  epsilon: false
  reward: {mode: scaled, w_map: 1.0, w_d: 1.0}
  predicted: A
flight:
  # Local NED (PX4's LOCAL_POSITION_NED) of the grid origin: the vehicle's local position at its
  # take-off point is origin + start_m, so with the vehicle booted at the start point use -start_m.
  origin_ned_m: [-1.0, -1.0]
  ceiling_m: 2.0             # the guard refuses any setpoint above this (hard cap 120 m)
  settle_tolerance_m: 0.75   # PX4 hovers within 0.70 m (p95) at stock sensor noise
  min_hop_s: 1.5
  stop_action: hold          # SIGINT/SIGTERM (systemctl stop) while airborne
  end_action: land           # after the last step
  step_timeout_s: 30
  scan_timeout_s: 5
  scan_retries: 2
  vehicle_id: uav1
  setpoint_rate_hz: 20
