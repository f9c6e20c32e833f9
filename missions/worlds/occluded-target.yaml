# Held-out world (issue 10): a 10 m x 10 m room split by a wall (x = 6..6.5 m, y = 0..6 m) between
# the start and the target, so the target is out of line of sight until the UAV has flown round the
# wall's north end. 0.5 m cells (21 x 21).
name: occluded-target
area: {x_min_m: 0.0, x_max_m: 10.0, y_min_m: 0.0, y_max_m: 10.0, cell_m: 0.5}
objects:
  - {name: occluding-wall, x_m: [6.0, 6.5], y_m: [0.0, 6.0]}
  - {name: crate, x_m: [2.5, 3.5], y_m: [7.0, 7.5]}
target: {x_m: 9.0, y_m: 2.0}
link_budget: {}   # docs/model.md C.4 defaults
