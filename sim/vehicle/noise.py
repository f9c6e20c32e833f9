"""PX4-like position noise of the simulated vehicle (pure, seeded, no I/O).

What PX4 v1.16 does (observed on a PX4 v1.16 SIH SITL quadrotor with its stock sensor noise,
LOCAL_POSITION_NED against a constant offboard setpoint while hovering): the reported position
wanders around the setpoint by 0.34-0.42 m on average horizontally (p95 0.70-0.76 m), 0.08-0.18 m
vertically (p95 0.19-0.37 m); the reported horizontal speed is 0.35 m/s on average (p95 0.6 m/s);
the position error decorrelates in about 2 s (1.6-2.6 s per axis, lag at which the autocorrelation
falls below 1/e), the velocity in about 1.3 s. At a quarter of the sensor noise: 0.13 m mean,
0.19 m p95 horizontally, speed 0.19 m/s mean, 0.27 m/s p95. The controller chases an estimate
that GPS noise drags around, so the vehicle itself moves.

The model (two parts, each per axis, independent between axes):

* **Wander of the true vehicle** (:class:`Wander`): a second-order Gauss-Markov process ``d``
  (a randomly driven damped oscillator, natural frequency ``WANDER_OMEGA_RAD_S``, damping
  ``WANDER_ZETA``) added to the position controller's target, with ``d'`` as velocity feed-forward.
  The true vehicle follows the disturbed target through its normal dynamics, so its velocity and
  acceleration stay physical. The flight model keeps an undisturbed *nominal* state next to it for
  its own decisions (settling, mode progress) and never lets the wander move the vehicle into a
  blocked point of the world.
* **Estimation error** (:class:`EstimateError`): the reported velocity is the true velocity plus a
  first-order Gauss-Markov error (``EST_VEL_*``, PX4's EKF velocity is noisier than the motion it
  describes). The reported position is the truth plus an optional first-order Gauss-Markov error of
  ``estimate_error_m`` per horizontal axis (correlation time ``EST_POS_TAU_S``), 0 by default: the
  telemetry shows only estimate against setpoint, which the wander reproduces; how far PX4's EKF is
  from the truth cannot be seen in it. A radar beside PX4 that takes its pose from the telemetry
  (``radarnav radar``) has no such error either. With 0.08 m the map error among observed cells of
  the default mission rises from 0.028 to 0.072 (6 seeds, ``make bench``, section px4_noise): the estimator
  takes the pose it is told.

``scale`` is PX4's sensor-noise scale (1 = stock, 0 = exact): a standard deviation ``s1`` at scale 1
becomes ``s1 * scale ** k``. The exponents ``k`` come from the two measured levels (stock and a
quarter): PX4's closed loop does not shrink linearly with its sensor noise, the velocity hardly at
all. With ``scale = 0`` nothing is drawn and the vehicle is exact and deterministic.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

WANDER_H_STD_M = 0.28
"""Per horizontal axis, standard deviation of the true position around the target at scale 1."""
WANDER_V_STD_M = 0.14
"""Vertical standard deviation of the true position at scale 1."""
WANDER_OMEGA_RAD_S = 0.7
"""Natural frequency of the wander (sets the speed: std of d' = omega * std of d)."""
WANDER_ZETA = 0.3
"""Damping ratio of the wander (with omega: position decorrelates in ~2 s, its velocity in ~1.3 s)."""
WANDER_EXPONENT = 0.8

EST_POS_TAU_S = 2.0
"""Correlation time of the (optional) reported-position error around the truth."""

EST_VEL_H_STD_M_S = 0.18
"""Per horizontal axis, standard deviation of the reported velocity around the truth at scale 1."""
EST_VEL_V_STD_M_S = 0.05
EST_VEL_TAU_S = 1.3
EST_VEL_EXPONENT = 0.15

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


def scaled_std(std_at_1: float, scale: float, exponent: float) -> float:
    """``std_at_1 * scale ** exponent`` (0 for scale 0)."""
    return 0.0 if scale <= 0.0 else std_at_1 * scale**exponent


class _GaussMarkov1:
    """First-order Gauss-Markov (Ornstein-Uhlenbeck) process, exact discretisation, stationary start."""

    def __init__(self, std: float, tau_s: float, rng: random.Random) -> None:
        self.std, self.tau_s, self.rng = std, tau_s, rng
        self.value = rng.gauss(0.0, std) if std > 0.0 else 0.0

    def step(self, dt: float) -> float:
        if self.std > 0.0:
            phi = math.exp(-dt / self.tau_s)
            self.value = phi * self.value + self.std * math.sqrt(1.0 - phi * phi) * self.rng.gauss(0.0, 1.0)
        return self.value


class _GaussMarkov2:
    """Second-order Gauss-Markov process: d'' = -w^2 d - 2 zeta w d' + q white, q set for std(d)."""

    def __init__(self, std: float, omega: float, zeta: float, rng: random.Random) -> None:
        self.std, self.omega, self.zeta, self.rng = std, omega, zeta, rng
        self.q = std * math.sqrt(4.0 * zeta * omega**3)
        self.d = 0.0
        self.d_dot = 0.0

    def reset(self) -> None:
        self.d = self.d_dot = 0.0

    def step(self, dt: float) -> None:
        if self.std <= 0.0:
            return
        w, z = self.omega, self.zeta
        acc = -w * w * self.d - 2.0 * z * w * self.d_dot
        self.d_dot += acc * dt + self.q * math.sqrt(dt) * self.rng.gauss(0.0, 1.0)
        self.d += self.d_dot * dt


@dataclass(frozen=True)
class WanderSample:
    """The disturbance of the position target (NED m) and its rate (feed-forward velocity, m/s)."""

    offset_m: Vec3
    rate_m_s: Vec3


class Wander:
    """The disturbance of the controller target that makes the true vehicle wander (see module doc)."""

    def __init__(self, scale: float, rng: random.Random) -> None:
        h = scaled_std(WANDER_H_STD_M, scale, WANDER_EXPONENT)
        v = scaled_std(WANDER_V_STD_M, scale, WANDER_EXPONENT)
        self._axes = [_GaussMarkov2(s, WANDER_OMEGA_RAD_S, WANDER_ZETA, rng) for s in (h, h, v)]

    def step(self, dt: float) -> None:
        for axis in self._axes:
            axis.step(dt)

    def reset(self) -> None:
        """Back to no disturbance (on the ground; after the wander had to be suppressed near an obstacle)."""
        for axis in self._axes:
            axis.reset()

    def sample(self) -> WanderSample:
        n, e, d = self._axes
        return WanderSample((n.d, e.d, d.d), (n.d_dot, e.d_dot, d.d_dot))


class EstimateError:
    """Reported minus true position and velocity (see module doc)."""

    def __init__(self, scale: float, rng: random.Random, position_std_m: float = 0.0) -> None:
        ph = position_std_m if scale > 0.0 else 0.0
        vh = scaled_std(EST_VEL_H_STD_M_S, scale, EST_VEL_EXPONENT)
        vv = scaled_std(EST_VEL_V_STD_M_S, scale, EST_VEL_EXPONENT)
        self._pos = [_GaussMarkov1(s, EST_POS_TAU_S, rng) for s in (ph, ph, 0.0)]
        self._vel = [_GaussMarkov1(s, EST_VEL_TAU_S, rng) for s in (vh, vh, vv)]

    def step(self, dt: float) -> None:
        for p in (*self._pos, *self._vel):
            p.step(dt)

    @property
    def position_m(self) -> Vec3:
        a, b, c = (p.value for p in self._pos)
        return a, b, c

    @property
    def velocity_m_s(self) -> Vec3:
        a, b, c = (p.value for p in self._vel)
        return a, b, c


class PositionNoise:
    """Wander and estimation error of one vehicle, seeded (deterministic per physics step)."""

    def __init__(self, scale: float, seed: int, estimate_error_m: float = 0.0) -> None:
        if not (math.isfinite(scale) and scale >= 0.0):
            raise ValueError(f"position noise scale must be >= 0, got {scale}")
        if not (math.isfinite(estimate_error_m) and estimate_error_m >= 0.0):
            raise ValueError(f"position estimate error must be >= 0 m, got {estimate_error_m}")
        self.scale = scale
        rng = random.Random(f"radarnav-vehicle-noise-{int(seed)}")
        self.wander = Wander(scale, rng)
        self.estimate = EstimateError(scale, rng, estimate_error_m)

    @property
    def enabled(self) -> bool:
        """False for scale 0: the vehicle is exact."""
        return self.scale > 0.0

    def step(self, dt: float) -> None:
        """Advance both processes by ``dt`` seconds of sim time."""
        if self.enabled:
            self.wander.step(dt)
            self.estimate.step(dt)
