# Non-optimised path T3: down to the bottom row, then along it (past object 1, in LOS of (10, 0)).
name: T3
description: "bottom row: 4 x -y to (1, 0.5), 9 x +x along y = 0.5 to (10, 0.5)"
start_m: [1.0, 4.5]
moves: [-y, -y, -y, -y, +x, +x, +x, +x, +x, +x, +x, +x, +x]
