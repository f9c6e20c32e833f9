# Held-out world (issue 10), larger than 20 m x 20 m: a 24 m x 24 m office floor, an east-west
# corridor (y = 11..13 m) between two rows of three 8 m rooms, each room with a 2 m door onto the
# corridor, a few pieces of furniture; the target in the far (north-east) room. 1 m cells (25 x 25).
name: office-floor
area: {x_min_m: 0.0, x_max_m: 24.0, y_min_m: 0.0, y_max_m: 24.0, cell_m: 1.0}
objects:
  - {name: corridor-wall-south-1, x_m: [0.0, 2.0], y_m: [10.0, 10.0]}
  - {name: corridor-wall-south-2, x_m: [5.0, 10.0], y_m: [10.0, 10.0]}
  - {name: corridor-wall-south-3, x_m: [13.0, 18.0], y_m: [10.0, 10.0]}
  - {name: corridor-wall-south-4, x_m: [21.0, 24.0], y_m: [10.0, 10.0]}
  - {name: corridor-wall-north-1, x_m: [0.0, 2.0], y_m: [14.0, 14.0]}
  - {name: corridor-wall-north-2, x_m: [5.0, 10.0], y_m: [14.0, 14.0]}
  - {name: corridor-wall-north-3, x_m: [13.0, 18.0], y_m: [14.0, 14.0]}
  - {name: corridor-wall-north-4, x_m: [21.0, 24.0], y_m: [14.0, 14.0]}
  - {name: room-wall-south-west, x_m: [8.0, 8.0], y_m: [0.0, 9.0]}
  - {name: room-wall-south-east, x_m: [16.0, 16.0], y_m: [0.0, 9.0]}
  - {name: room-wall-north-west, x_m: [8.0, 8.0], y_m: [15.0, 24.0]}
  - {name: room-wall-north-east, x_m: [16.0, 16.0], y_m: [15.0, 24.0]}
  - {name: desk-south-west, x_m: [2.0, 3.0], y_m: [3.0, 4.0]}
  - {name: desk-south-middle, x_m: [11.0, 13.0], y_m: [5.0, 5.0]}
  - {name: table-north-middle, x_m: [11.0, 12.0], y_m: [19.0, 20.0]}
  - {name: cabinet-north-east, x_m: [22.0, 23.0], y_m: [17.0, 17.0]}
target: {x_m: 20.0, y_m: 21.0}
link_budget: {}   # docs/model.md C.4 defaults
