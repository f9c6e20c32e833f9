"""The reproducibility contract (docs/model.md E.4): every random draw of a mission, and its generator.

Each draw has its own generator, seeded by ``(seed, stream, index)`` alone
(``np.random.default_rng([seed, stream, index])``), so a draw never depends on what else was drawn
before it, nor in which process or order:

* scan energies of step k: ``step_rng(seed, STREAM_RADAR, k)``, detector statistic of step k:
  ``step_rng(seed, STREAM_DETECTOR, k)`` (``measurement_rngs(seed, k)``); drawn by the offline
  simulator and the radar plugin alike, through ``WorldSensors.measure``;
* the scan at the start point (step -1, ``policy.initial_scan``): the same streams plus
  ``INITIAL_STREAM_OFFSET``, index 0 (``measurement_rngs(seed, -1)``; an index is never negative);
* the n-th unscheduled scan (a trigger without a step, radar plugin only): the same streams plus
  ``ON_DEMAND_STREAM_OFFSET``, index n (``on_demand_rngs(seed, n)``);
* the epsilon draw of step k (eq. (eps), E.3): ``step_rng(seed, STREAM_EPSILON, k)``, one uniform u
  and, if u < eps(k), one uniform admissible move ``ok[rng.integers(len(ok))]`` (the agent);
* the random baseline of step k: ``step_rng(seed, STREAM_POLICY, k)`` (the policy's ``rng``);
* the world's target of a world that draws it per episode (``target_draw``):
  ``step_rng(seed, STREAM_WORLD_TARGET, 0)`` (``world_target_rng(seed)``), one integer index into its
  cells; drawn by the simulator only (the world is ground truth, the planner never reads it).

Why live == offline: the agent is deterministic given its measurements, the radar plugin and the
offline simulator take the measurements of step k from the same two generators
(``measurement_rngs(seed, k)``) at the same lattice point, and the agent's own draws depend only on
(seed, k). A live flight therefore reproduces the offline episode of the same seed step for step, and a
daemon restarted from a checkpoint continues it (no generator state to save).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

STREAM_RADAR = 1
STREAM_DETECTOR = 2
STREAM_EPSILON = 3
STREAM_POLICY = 4
STREAM_WORLD_TARGET = 5
#: Streams of step -1 (the scan at the start point): ``STREAM + INITIAL_STREAM_OFFSET``, index 0.
INITIAL_STREAM_OFFSET = 1000
#: Streams of unscheduled scans: ``STREAM + ON_DEMAND_STREAM_OFFSET``, index n for the n-th one.
ON_DEMAND_STREAM_OFFSET = 2000


def step_rng(seed: int, stream: int, step: int) -> np.random.Generator:
    """Independent generator for (seed, stream, step): reproducible whatever else was drawn."""
    return np.random.default_rng([int(seed), int(stream), int(step)])


class MeasurementRngs(NamedTuple):
    """The two generators of one measurement: scan energies (``radar``) and detector statistic."""

    radar: np.random.Generator
    detector: np.random.Generator


def measurement_rngs(seed: int, step: int) -> MeasurementRngs:
    """The generators of mission step ``step`` (-1 = the scan at the start point)."""
    if step >= 0:
        return MeasurementRngs(step_rng(seed, STREAM_RADAR, step), step_rng(seed, STREAM_DETECTOR, step))
    if step == -1:
        return MeasurementRngs(
            step_rng(seed, STREAM_RADAR + INITIAL_STREAM_OFFSET, 0),
            step_rng(seed, STREAM_DETECTOR + INITIAL_STREAM_OFFSET, 0),
        )
    raise ValueError(f"step must be >= -1, got {step}")


def on_demand_rngs(seed: int, n: int) -> MeasurementRngs:
    """The generators of the n-th unscheduled scan."""
    return MeasurementRngs(
        step_rng(seed, STREAM_RADAR + ON_DEMAND_STREAM_OFFSET, n),
        step_rng(seed, STREAM_DETECTOR + ON_DEMAND_STREAM_OFFSET, n),
    )


def world_target_rng(seed: int) -> np.random.Generator:
    """The generator of the world's target drawn for episode ``seed`` (``sim.world.World.for_seed``)."""
    return step_rng(seed, STREAM_WORLD_TARGET, 0)
