# Held-out world (issue 10), larger than 20 m x 20 m: a 22 m x 22 m warehouse with three rows of
# shelving and a pallet stack; the target at the far end of the last aisle. 1 m cells (23 x 23), so a
# scan's footprint and a look-ahead cost what they cost in the paper's room, and a 1 m move is one cell.
name: warehouse
area: {x_min_m: 0.0, x_max_m: 22.0, y_min_m: 0.0, y_max_m: 22.0, cell_m: 1.0}
objects:
  - {name: shelving-1, x_m: [5.0, 6.0], y_m: [3.0, 17.0]}
  - {name: shelving-2, x_m: [10.0, 11.0], y_m: [5.0, 19.0]}
  - {name: shelving-3, x_m: [15.0, 16.0], y_m: [3.0, 17.0]}
  - {name: pallets, x_m: [19.0, 20.0], y_m: [8.0, 10.0]}
target: {x_m: 20.0, y_m: 20.0}
link_budget: {}   # docs/model.md C.4 defaults
