# The reference scene of docs/model.md E.6 (the paper's Fig. 2): 10 m x 10 m open area, cells on a
# 0.5 m lattice (21 x 21), three objects given as inclusive ranges of cell centres.
name: paper-room
area: {x_min_m: 0.0, x_max_m: 10.0, y_min_m: 0.0, y_max_m: 10.0, cell_m: 0.5}
objects:
  - {name: object-1, x_m: [3.0, 4.0], y_m: [1.5, 3.0]}
  - {name: wall-segment, x_m: [5.0, 8.0], y_m: [3.5, 4.0]}
  - {name: object-3, x_m: [6.0, 7.0], y_m: [6.0, 8.0]}
target: {x_m: 10.0, y_m: 0.0}
link_budget: {}   # docs/model.md C.4 defaults: 6.5 GHz, 500 MHz, EIRP -14.3 dBm, N_s = 200
