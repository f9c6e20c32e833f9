# Non-optimised path T2: a loop through the upper-left quadrant, ending south of object 3.
name: T2
description: "loop: 4 x +y to (1, 8.5), 4 x +x to (5, 8.5), 4 x -y to (5, 4.5), +x to (6, 4.5)"
start_m: [1.0, 4.5]
moves: [+y, +y, +y, +y, +x, +x, +x, +x, -y, -y, -y, -y, +x]
