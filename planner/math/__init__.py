"""Pure math of the paper: radar model, occupancy update, detector, LOS, entropy. No I/O, numpy-vectorized."""
