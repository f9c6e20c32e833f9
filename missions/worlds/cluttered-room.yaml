# Held-out world (issue 10): a 12 m x 12 m room with ten small objects (furniture, boxes) scattered
# over it; the target in the far corner from the start. 0.5 m cells (25 x 25).
name: cluttered-room
area: {x_min_m: 0.0, x_max_m: 12.0, y_min_m: 0.0, y_max_m: 12.0, cell_m: 0.5}
objects:
  - {name: box-1, x_m: [2.5, 3.0], y_m: [3.5, 4.0]}
  - {name: box-2, x_m: [4.5, 5.0], y_m: [1.5, 2.0]}
  - {name: chair-1, x_m: [3.5, 4.0], y_m: [7.5, 8.0]}
  - {name: desk-1, x_m: [6.0, 7.0], y_m: [4.5, 5.0]}
  - {name: desk-2, x_m: [8.5, 9.5], y_m: [2.5, 3.0]}
  - {name: cabinet-1, x_m: [5.5, 6.0], y_m: [9.0, 10.0]}
  - {name: box-3, x_m: [8.0, 8.5], y_m: [7.0, 7.5]}
  - {name: plant-1, x_m: [10.5, 11.0], y_m: [5.5, 6.0]}
  - {name: chair-2, x_m: [1.5, 2.0], y_m: [10.0, 10.5]}
  - {name: box-4, x_m: [9.5, 10.0], y_m: [9.5, 10.0]}
target: {x_m: 11.0, y_m: 11.0}
link_budget: {}   # docs/model.md C.4 defaults
