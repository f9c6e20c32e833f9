# Held-out world (issue 10): two 8 m x 10 m rooms joined by a door (y = 4.5..5.5 m) in the wall at
# x = 8 m; the target is in the far room. 16 m x 10 m, 0.5 m cells (33 x 21).
name: two-rooms
area: {x_min_m: 0.0, x_max_m: 16.0, y_min_m: 0.0, y_max_m: 10.0, cell_m: 0.5}
objects:
  - {name: wall-south-of-door, x_m: [8.0, 8.0], y_m: [0.0, 4.0]}
  - {name: wall-north-of-door, x_m: [8.0, 8.0], y_m: [6.0, 10.0]}
  - {name: table-west, x_m: [3.0, 4.0], y_m: [6.5, 7.5]}
  - {name: cupboard-west, x_m: [5.0, 6.0], y_m: [1.0, 1.5]}
  - {name: shelf-east, x_m: [11.0, 13.0], y_m: [2.0, 2.5]}
target: {x_m: 14.0, y_m: 8.0}
link_budget: {}   # docs/model.md C.4 defaults
