# Held-out world (issue 10): the hall (hall.yaml) with its target drawn per episode, uniform over the
# free cells of the whole area (target_draw), from the episode seed's world stream (docs/model.md E.4):
# the distribution of targets the planner's location prior (every cell) describes; hall.yaml is one
# sample of it, target (19, 20). 1 m cells (25 x 25), 3 x 3 grid of 2 m x 2 m booths.
name: hall-drawn-target
area: {x_min_m: 0.0, x_max_m: 24.0, y_min_m: 0.0, y_max_m: 24.0, cell_m: 1.0}
objects:
  - {name: booth-1, x_m: [5.0, 6.0], y_m: [5.0, 6.0]}
  - {name: booth-2, x_m: [11.0, 12.0], y_m: [5.0, 6.0]}
  - {name: booth-3, x_m: [17.0, 18.0], y_m: [5.0, 6.0]}
  - {name: booth-4, x_m: [5.0, 6.0], y_m: [11.0, 12.0]}
  - {name: booth-5, x_m: [11.0, 12.0], y_m: [11.0, 12.0]}
  - {name: booth-6, x_m: [17.0, 18.0], y_m: [11.0, 12.0]}
  - {name: booth-7, x_m: [5.0, 6.0], y_m: [17.0, 18.0]}
  - {name: booth-8, x_m: [11.0, 12.0], y_m: [17.0, 18.0]}
  - {name: booth-9, x_m: [17.0, 18.0], y_m: [17.0, 18.0]}
target_draw: {x_m: [0.0, 24.0], y_m: [0.0, 24.0]}
link_budget: {}   # docs/model.md C.4 defaults
