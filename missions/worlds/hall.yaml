# Held-out world (issue 10), larger than 20 m x 20 m: a 24 m x 24 m open hall with a 3 x 3 grid of
# 2 m x 2 m booths; the target behind the far booth, off the diagonal from the start. 1 m cells (25 x 25).
name: hall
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
target: {x_m: 19.0, y_m: 20.0}
link_budget: {}   # docs/model.md C.4 defaults
