# Held-out world (issue 10): the warehouse (warehouse.yaml) with its target drawn per episode, uniform
# over the free cells of the back half (target_draw: the region of the scenario's prior), from the
# episode seed's world stream (docs/model.md E.4). It stands for the distribution of warehouses the
# planner's location prior describes (its free cells); warehouse.yaml is one sample of it, target (20, 20).
name: warehouse-drawn-target
area: {x_min_m: 0.0, x_max_m: 22.0, y_min_m: 0.0, y_max_m: 22.0, cell_m: 1.0}
objects:
  - {name: shelving-1, x_m: [5.0, 6.0], y_m: [3.0, 17.0]}
  - {name: shelving-2, x_m: [10.0, 11.0], y_m: [5.0, 19.0]}
  - {name: shelving-3, x_m: [15.0, 16.0], y_m: [3.0, 17.0]}
  - {name: pallets, x_m: [19.0, 20.0], y_m: [8.0, 10.0]}
target_draw: {x_m: [0.0, 22.0], y_m: [11.0, 22.0]}
link_budget: {}   # docs/model.md C.4 defaults
