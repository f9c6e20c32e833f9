# Held-out world (issue 10): a 3 m wide corridor along x with a side room north of it, joined by a
# 2.5 m door (free cells x = 13.5..15.5 m); the target is in the side room, so the line of sight from the corridor
# is blocked by the north wall except near the door. 20 m x 8 m, 0.5 m cells (41 x 17).
name: corridor
area: {x_min_m: 0.0, x_max_m: 20.0, y_min_m: 0.0, y_max_m: 8.0, cell_m: 0.5}
objects:
  - {name: south-wall, x_m: [0.0, 20.0], y_m: [1.0, 1.0]}
  - {name: north-wall-west, x_m: [0.0, 13.0], y_m: [5.0, 5.0]}
  - {name: north-wall-east, x_m: [16.0, 20.0], y_m: [5.0, 5.0]}
  - {name: cabinet, x_m: [6.0, 7.0], y_m: [3.5, 4.0]}
  - {name: room-table, x_m: [10.0, 11.5], y_m: [6.5, 7.0]}
target: {x_m: 18.0, y_m: 7.0}
link_budget: {}   # docs/model.md C.4 defaults
