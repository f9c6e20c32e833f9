# Held-out world (issue 10): a 12 m x 12 m office with a partition and furniture and no target
# (target: null): every detection is a false alarm, at the configured P_FA* per scan (C.6).
# 0.5 m cells (25 x 25).
name: empty-office
area: {x_min_m: 0.0, x_max_m: 12.0, y_min_m: 0.0, y_max_m: 12.0, cell_m: 0.5}
objects:
  - {name: partition, x_m: [5.0, 5.0], y_m: [3.0, 9.0]}
  - {name: desk-1, x_m: [2.0, 3.0], y_m: [9.5, 10.0]}
  - {name: desk-2, x_m: [8.0, 9.0], y_m: [2.0, 2.5]}
  - {name: cabinet, x_m: [9.5, 10.5], y_m: [8.0, 8.5]}
target: null
link_budget: {}   # docs/model.md C.4 defaults
