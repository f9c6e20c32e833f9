"""Policies (docs/model.md D and E): rewards, the look-ahead of Algorithm 1 and the baselines.

Pure planning code: it sees the belief, its own position, the proximity verdict and the mission's
target hypothesis, never a world file (this package must not import ``sim``).
"""
