"""The belief MDP of a mission as a Gymnasium environment (docs/gym.md): ``radarnav/Mission-v0``.

One episode is one offline mission (docs/model.md E.4) of ``planner.agent.Agent`` against the true world
of ``sim.sensors.WorldSensors``, the same step as ``sim.offline.run_episode``, with the action chosen by
the caller instead of the look-ahead:

* observation (a ``Dict``): ``belief`` the occupancy probabilities b_k of every cell (B, float32, shape
  of the grid, x index first), ``position`` the UAV's lattice point as indices into the points inside
  the geofence (``MultiDiscrete``; ``(0, 0)`` = the lowest x and y lattice point of the area, E.1),
  ``step`` the step counter k (``Discrete(T_M + 1)``);
* action: ``Discrete(4)``, the moves +x, -x, +y, -y of E.1 (``Discrete(5)`` with ``policy.hover``, the
  fifth is hover);
* ``info["action_mask"]`` (int8, one per action): the first-move mask of E.1 (proximity verdict AND
  MAP map AND geofence), the mask the look-ahead plans with. An action the mask refuses is not flown:
  the setpoint guard (``planner.safety.guard_setpoint``) refuses it and the UAV hovers at its point;
  ``info["refused"]`` names the rule, ``info["collision"]`` (the move checked against the true map,
  as the offline simulator does) is therefore always False;
* reward: the joint reward of the step (D.1, D.3), w_map r_map(H_{k+1}) + w_d P_D(p_{k+1}) with the
  realised posterior entropy and the P_D of the true line of sight (in a world without a target
  1 - P_FA, the probability of the correct "no target"), the summand of the episode's
  ``discounted_reward`` (sum_k gamma^k r_k; ``sim.offline.episode_metrics``);
* termination at k = T_M (``terminated``; the step is part of the observation, so the end is a state
  of the MDP, never a truncation);
* ``reset(seed=S)`` flies the mission with seed S: the measurements come from the generators of
  ``planner.random_streams`` (E.4), so an episode is the one ``radarnav simulate --seed S`` flies with the
  same actions. ``reset()`` without a seed draws the episode seed from ``np_random``.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from planner.agent import Agent, Decision
from planner.catalog import resolve
from planner.math.detector import detection_probability, threshold
from planner.math.lattice import HOVER_INDEX, action_set, move_admissible
from planner.math.radar import Pose
from planner.mission import Mission
from planner.random_streams import measurement_rngs
from planner.safety import UnsafeSetpoint, guard_setpoint
from planner.validation import ConfigError
from sim.offline import EpisodeResult, episode_metrics, load_sim_mission, world_sensors
from sim.sensors import Measurement
from sim.world import World, check_world

ENV_ID = "radarnav/Mission-v0"

Observation = dict[str, Any]
#: A policy of the plug-in form (docs/gym.md): observation -> action, or (observation, info) -> action.
PolicyFn = Callable[..., Any]


def mission_file(mission: str | Path) -> Path:
    """The mission file ``mission`` names: a bundled mission name (``planner.catalog``) or a path."""
    return resolve("mission", mission)


class MissionEnv(gym.Env[Observation, np.int64]):
    """The belief MDP of one mission (see the module docstring and docs/gym.md).

    ``mission``: a mission name (``default``, ``paper-4x4-t1`` ...), a mission file, or a ``Mission``
    (then ``world`` is required); ``steps`` overrides T_M (a shorter episode, e.g. for smoke tests)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        mission: str | Path | Mission = "default",
        world: World | None = None,
        steps: int | None = None,
    ) -> None:
        if isinstance(mission, Mission):
            if world is None:
                raise ConfigError(f"world = None: a Mission object ({mission.name}) needs its World")
            check_world(mission, world, mission.name)
        else:
            mission, loaded = load_sim_mission(mission_file(mission))
            world = world or loaded
        if steps is not None:
            if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
                raise ConfigError(f"steps = {steps!r}: must be an integer >= 1")
            mission = mission.model_copy(update={"steps": steps})
        self.mission: Mission = mission
        self._world_file = world  # a world that draws its target gives each episode seed its own
        self.world: World = world.for_seed(0)
        self.sensors = world_sensors(self.world, mission.radar)
        self.hover = mission.policy.hover
        self.n_actions = len(action_set(self.hover))
        grid = mission.grid
        probe = Agent(mission, 0)
        i_lo, i_hi, j_lo, j_hi = probe.lattice.index_bounds(grid)
        self._lattice_lo = (i_lo, j_lo)
        self.observation_space = spaces.Dict(
            {
                "belief": spaces.Box(0.0, 1.0, shape=grid.shape, dtype=np.float32),
                "position": spaces.MultiDiscrete([i_hi - i_lo + 1, j_hi - j_lo + 1]),
                "step": spaces.Discrete(mission.steps + 1),
            }
        )
        self.action_space = spaces.Discrete(self.n_actions)
        self._xi = float(threshold(mission.detector.pfa_target, world.link_budget.n_samples))
        w = mission.policy.reward
        self._w_map, self._w_d = w.w_map, w.w_d
        self.agent: Agent = probe
        self.seed_value = 0
        self.records: list[dict[str, Any]] = []
        self._proximity: np.ndarray = np.zeros(self.n_actions, dtype=bool)
        self._expert: Decision | None = None

    # --- observation and info ----------------------------------------------------------------
    def _obs(self) -> Observation:
        i, j = self.agent.cell
        return {
            "belief": self.agent.belief.belief.astype(np.float32),
            "position": np.array([i - self._lattice_lo[0], j - self._lattice_lo[1]], dtype=np.int64),
            "step": int(self.agent.step),
        }

    def action_mask(self) -> np.ndarray:
        """The first-move mask (E.1) at the current point, int8 per action (all zero: none admissible)."""
        if self.agent.done:
            return np.zeros(self.n_actions, dtype=np.int8)
        return self.agent.first_move_mask(self._proximity).astype(np.int8)

    def _info(self, **extra: Any) -> dict[str, Any]:
        return {
            "action_mask": self.action_mask(),
            "position_m": self.agent.position_m,
            "seed": self.seed_value,
            **extra,
        }

    def _measure(self, step: int) -> Measurement:
        x, y = self.agent.position_m
        return self.sensors.measure(Pose(x, y), measurement_rngs(self.seed_value, step), self.hover)

    def _truth(self, m: Measurement) -> dict[str, Any]:
        det = m.detection
        return {
            "true_pd": float(detection_probability(det.noncentrality, self._xi, det.n_samples)),
            "true_los": bool(det.los),
            "noncentrality": float(det.noncentrality),
        }

    # --- the Gymnasium API ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        """Start the mission with episode seed ``seed`` (E.4), else one drawn from ``np_random``."""
        super().reset(seed=seed)
        self.seed_value = int(seed) if seed is not None else int(self.np_random.integers(0, 2**32))
        self.world = self._world_file.for_seed(self.seed_value)
        self.sensors = world_sensors(self.world, self.mission.radar)
        self.agent = Agent(self.mission, self.seed_value)
        self.records = []
        self._expert = None
        self._proximity = self.sensors.proximity(*self.agent.position_m, self.hover)
        if self.agent.awaiting_initial_scan:  # policy.initial_scan: the scan at the start point (step -1)
            m = self._measure(-1)
            rec = self.agent.observe_initial(m.scan, m.detection.statistic)
            self.records.append({**rec.as_dict(), **self._truth(m), "collision": False})
        return self._obs(), self._info(refused=None, collision=False)

    def lookahead_action(self) -> int:
        """The mission policy's own choice at this step (Algorithm 1 with the epsilon draw, E.2-E.3);
        stepping with it records the same decision as ``radarnav simulate``."""
        if self.agent.done:
            raise RuntimeError("the episode has terminated: call reset()")
        self._expert = self.agent.decide(self._proximity)
        return self._expert.action

    def step(self, action: Any) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        if self.agent.done:
            raise RuntimeError("step() after termination: call reset()")
        a = int(action)
        if not (0 <= a < self.n_actions) or a != action:
            raise ValueError(f"action = {action!r}: not in {self.action_space}")
        agent = self.agent
        x, y = agent.position_m
        refused: str | None = None
        expert, self._expert = self._expert, None
        if expert is not None and expert.step == agent.step and expert.action == a:
            decision = expert  # the look-ahead's own decision (its q, explored flag and timing)
        else:
            decision = agent.decide_external(self._proximity, a)
            mask = agent.first_move_mask(self._proximity)
            try:
                guard_setpoint(
                    self.mission.grid,
                    agent.belief.map_hat(),
                    (x, y),
                    decision.position_m,
                    self.mission.altitude_m,
                    self._proximity[: len(action_set(False))],
                    max_altitude_m=self.mission.flight.ceiling_m,
                )
                if a != HOVER_INDEX and not mask[a]:
                    refused = f"move {decision.action_name} from ({x}, {y}) m is not admissible (E.1)"
            except UnsafeSetpoint as exc:
                refused = str(exc)
            if refused is not None:  # the guard refused the move: hover at the current point
                decision = agent.decide_external(self._proximity, HOVER_INDEX)
        agent.apply(decision)
        nx, ny = agent.position_m
        moved = (nx, ny) != (x, y)
        grid, truth = self.mission.grid, self.sensors.truth
        collision = moved and not move_admissible(grid, truth, x, y, nx - x, ny - y)
        collision = bool(collision or self.world.is_blocked(nx, ny))
        m = self._measure(decision.step)
        self._proximity = m.proximity
        rec = agent.observe(m.scan, m.detection.statistic)
        truth_fields = self._truth(m)
        self.records.append({**rec.as_dict(), **truth_fields, "collision": collision})
        reward = self._w_map * rec.reward_map + self._w_d * self._detection_term(truth_fields["true_pd"])
        info = self._info(refused=refused, collision=collision, action_flown=decision.action)
        return self._obs(), float(reward), agent.done, False, info

    # --- the episode as the offline simulator reports it -----------------------------------------
    def _detection_term(self, true_pd: float) -> float:
        """The step's detection term as ``sim.offline`` scores it: P_D with the true LOS, or in a world
        without a target the probability of the correct decision "no target", 1 - P_FA."""
        return true_pd if self.world.target is not None else 1.0 - true_pd

    def episode_result(self, policy: str) -> EpisodeResult:
        """The episode so far as ``sim.offline.run_episode`` returns it (records, belief, metrics)."""
        target = self.world.target
        result = EpisodeResult(
            mission=self.mission.name,
            policy=policy,
            seed=self.seed_value,
            start_m=self.mission.start_m,
            records=list(self.records),
            belief=self.agent.belief,
            truth=self.sensors.truth,
            target_m=None if target is None else (target.x_m, target.y_m),
            gamma=self.mission.policy.gamma,
        )
        result.metrics = episode_metrics(result, self.agent)
        return result


class ActionMasking(gym.Wrapper[Observation, np.int64, Observation, np.int64]):
    """The admissibility mask for masking agents: ``action_masks()`` (the method sb3-contrib's
    ``MaskablePPO`` calls) and, with ``in_observation``, an ``action_mask`` entry of the observation
    (RLlib's convention). When no move is admissible every action hovers, so the mask is all ones."""

    def __init__(self, env: gym.Env[Observation, np.int64], in_observation: bool = False) -> None:
        super().__init__(env)
        self.in_observation = in_observation
        self._mask = np.ones(int(env.action_space.n), dtype=np.int8)  # type: ignore[attr-defined]
        if in_observation:
            base = env.observation_space
            assert isinstance(base, spaces.Dict)
            self.observation_space = spaces.Dict(
                {**base.spaces, "action_mask": spaces.MultiBinary(len(self._mask))}
            )

    def _with_mask(self, obs: Observation, info: dict[str, Any]) -> Observation:
        mask = np.asarray(info["action_mask"], dtype=np.int8)
        self._mask = mask if mask.any() else np.ones_like(mask)
        return {**obs, "action_mask": self._mask.copy()} if self.in_observation else obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Observation, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._with_mask(obs, info), info

    def step(self, action: Any) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_mask(obs, info), reward, terminated, truncated, info

    def action_masks(self) -> np.ndarray:
        """The current mask as booleans (one per action)."""
        return self._mask.astype(bool)


# --- a policy of the plug-in form, flown over one episode -----------------------------------------
def _takes_info(policy: PolicyFn) -> bool:
    try:
        params = inspect.signature(policy).parameters.values()
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind == p.VAR_POSITIONAL for p in params)


def action_index(raw: Any, n_actions: int, name: str) -> int:
    """The action a policy returned as an index (an int, a numpy integer or a one-element array such
    as Stable-Baselines3's ``predict`` gives); anything else raises ``ConfigError`` naming the policy."""
    try:
        arr = np.asarray(raw).reshape(-1)
        value = float(arr[0]) if arr.size == 1 and arr.dtype.kind in "iuf" else math.nan
    except (TypeError, ValueError):
        value = math.nan
    if not (value.is_integer() and 0 <= value < n_actions):
        raise ConfigError(f"policy {name}: returned {raw!r}, not an action index in 0..{n_actions - 1}")
    return int(value)


def run_policy_episode(env: MissionEnv, seed: int, policy: PolicyFn, name: str) -> EpisodeResult:
    """Fly one episode of ``env`` with seed ``seed``, each action ``policy(obs)`` (or ``policy(obs,
    info)`` for a callable of two positional parameters); the result as ``run_episode`` returns it, each
    step's ``decision_time_s`` the time the policy took."""
    with_info = _takes_info(policy)
    obs, info = env.reset(seed=seed)
    terminated = False
    while not terminated:
        t0 = time.perf_counter()
        raw = policy(obs, info) if with_info else policy(obs)
        elapsed_s = time.perf_counter() - t0
        obs, _, terminated, _, info = env.step(action_index(raw, env.n_actions, name))
        env.records[-1]["decision_time_s"] = elapsed_s  # the policy's own time, as the look-ahead's
    return env.episode_result(name)


def discounted_return(rewards: list[float], gamma: float) -> float:
    """sum_k gamma^k r_k (D.1, E.2's discount): the episode's ``discounted_reward``."""
    return float(sum(gamma**k * r for k, r in enumerate(rewards)))


gym.register(id=ENV_ID, entry_point=f"{__name__}:MissionEnv")
