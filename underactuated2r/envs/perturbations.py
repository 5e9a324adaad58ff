"""Perturbations of Underactuated2R-v0 for robustness studies: Gymnasium wrappers, all off by default.

The categories are the usual ones of robustness benchmarks for underactuated arms:

| category | how | where in ``info["perturbation"]`` |
|---|---|---|
| model mismatch, fixed | env kwargs (``m2=0.55``) or ``params=ArmParameters().scaled(m2=1.1)`` | — (``env.unwrapped.params``) |
| domain randomisation | ``DomainRandomization``: scale factors or values drawn per episode | ``domain_randomization`` |
| passive-joint friction | env kwargs ``b2`` (viscous) and ``coulomb2`` (Coulomb), or randomised by ``DomainRandomization`` ``values`` | — |
| encoder | ``EncoderQuantization``: angles quantised to ``counts`` per turn, speeds differenced or true | ``encoder`` |
| measurement noise | ``ObservationNoise``: Gaussian on angles and speeds | ``observation_noise`` |
| actuator noise | ``ActionNoise``: Gaussian torque noise (N m) | ``action_noise`` |
| actuator lag | ``ActuatorLag``: first-order lag (time constant or responsiveness) | ``actuator_lag`` |
| action delay | ``ActionDelay``: the torque commanded ``k`` control steps ago | ``action_delay`` |
| observation delay | ``ObservationDelay``: the observation of ``k`` control steps ago | ``observation_delay`` |
| disturbance | ``Disturbance``: a step or impulse torque on either joint | ``disturbance`` |

Every stochastic wrapper draws from its own generator, seeded from the seed passed to
``reset`` (and its own key), so a seed fixes the perturbation, and a perturbation never
shifts the env's own task draws: the same seed gives the same tasks with and without it.
``info["state"]``, ``info["error"]`` and ``info["is_success"]`` stay the true plant's, so
scores measure the plant, not the corrupted measurement. ``apply_perturbations``
stacks the wrappers in the order a real loop has them (plant, actuator, sensor).
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import math
import zlib
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from underactuated2r._validate import finite, integer
from underactuated2r.envs.underactuated2r import Underactuated2REnv, _action_value
from underactuated2r.model import ArmParameters

__all__ = [
    "ActionDelay",
    "ActionNoise",
    "ActuatorLag",
    "Disturbance",
    "DomainRandomization",
    "EncoderQuantization",
    "ObservationDelay",
    "ObservationNoise",
    "apply_perturbations",
    "realistic_rig",
]

_PARAMETER_NAMES = tuple(f.name for f in dataclasses.fields(ArmParameters))


def _check_number(name: str, value: Any, low: float, high: float | None = None, *, low_open: bool = False) -> float:
    return finite(name, value, low=low, high=high, low_open=low_open)


def _check_steps(name: str, value: Any) -> int:
    return integer(f"{name} (control steps)", value, low=0, high=1000)


def _base(env: gym.Env) -> Underactuated2REnv:
    base = env.unwrapped
    if not isinstance(base, Underactuated2REnv):
        raise ValueError(f"perturbation wrappers need an Underactuated2R env, got {type(base).__name__}")
    return base


class _Perturbation(gym.Wrapper):
    """Common part: a private generator seeded from ``reset(seed=...)`` and an ``info`` entry."""

    key = "perturbation"

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.base = _base(env)
        self._rng: np.random.Generator | None = None

    def _reseed(self, seed: int | None) -> np.random.Generator:
        # The key goes into the seed sequence so that two wrappers given one seed draw independent streams.
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(self.key.encode()),)))
        elif self._rng is None:  # never seeded: fresh entropy, as Gymnasium does for an unseeded env
            self._rng = np.random.default_rng()
        return self._rng

    @property
    def rng(self) -> np.random.Generator:
        return self._reseed(None)

    def _report(self, info: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
        info.setdefault("perturbation", {})[self.key] = values
        return info


class DomainRandomization(_Perturbation):
    """New physical parameters at every reset: scale factors of the nominal arm, or absolute values.

    Args:
        env: an Underactuated2R env (the nominal arm is its ``params`` when wrapped).
        scales: field -> factor (fixed) or ``(low, high)`` (uniform per episode), e.g.
            ``{"m2": (0.9, 1.1), "l1": 0.95}``.
        values: field -> value or ``(low, high)``, for fields whose nominal is 0, e.g.
            ``{"b2": (0.0, 0.01), "coulomb2": (0.0, 0.005)}`` (passive-joint friction).

    Every corner of the ranges is checked to be a valid ``ArmParameters`` at
    construction, so a reset never fails on a draw.

    The drawn plant is the env's ``params``, so a controller built by ``from_env`` after
    a reset would be told the truth: pass it the nominal model (``params=``) instead.
    """

    key = "domain_randomization"

    def __init__(
        self,
        env: gym.Env,
        scales: Mapping[str, float | tuple[float, float]] | None = None,
        values: Mapping[str, float | tuple[float, float]] | None = None,
    ) -> None:
        super().__init__(env)
        self.nominal = self.base.params
        self.scales = self._ranges("scales", scales or {}, low=0.0, low_open=True)
        self.values = self._ranges("values", values or {}, low=0.0, low_open=False)
        both = set(self.scales) & set(self.values)
        if both:
            raise ValueError(f"DomainRandomization: field(s) {sorted(both)} given in both scales and values")
        corners = [[(name, bound) for bound in sorted(set(r))] for name, r in {**self.scales, **self.values}.items()]
        for corner in itertools.product(*corners):
            try:
                self._params(dict(corner))
            except ValueError as exc:
                raise ValueError(
                    f"DomainRandomization: the range corner {dict(corner)} is not a valid arm: {exc}"
                ) from exc
        self.factors: dict[str, float] = {}

    @staticmethod
    def _ranges(
        label: str, spec: Mapping[str, float | tuple[float, float]], low: float, low_open: bool
    ) -> dict[str, tuple[float, float]]:
        out = {}
        for name, value in spec.items():
            if name not in _PARAMETER_NAMES:
                raise ValueError(f"DomainRandomization {label}: unknown field {name!r}; fields are {_PARAMETER_NAMES}")
            pair = tuple(value) if isinstance(value, (tuple, list)) else (value, value)
            if len(pair) != 2:
                raise ValueError(
                    f"DomainRandomization {label}[{name!r}] must be a number or (low, high), got {value!r}"
                )
            lo = _check_number(f"DomainRandomization {label}[{name!r}] low", pair[0], low, low_open=low_open)
            hi = _check_number(f"DomainRandomization {label}[{name!r}] high", pair[1], low, low_open=low_open)
            if hi < lo:
                raise ValueError(f"DomainRandomization {label}[{name!r}] needs low <= high, got {value!r}")
            out[name] = (lo, hi)
        return out

    def _params(self, draw: dict[str, float]) -> ArmParameters:
        scaled = {k: v for k, v in draw.items() if k in self.scales}
        absolute = {k: v for k, v in draw.items() if k in self.values}
        return self.nominal.scaled(**scaled).replace(**absolute)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        rng = self._reseed(seed)
        draw = {
            name: float(rng.uniform(lo, hi)) if hi > lo else lo
            for name, (lo, hi) in {**self.scales, **self.values}.items()
        }
        self.base.set_params(self._params(draw))
        self.factors = draw
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._info(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._info(info)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        return self._report(info, {"draw": dict(self.factors), "H": self.base.params.H})


def _observation_kind(env: gym.Env, wrapper: str) -> bool:
    """Whether ``env`` has the goal env's ``Dict`` observation (else the (12,) Box); anything else raises."""
    space = env.observation_space
    goal_conditioned = isinstance(space, spaces.Dict)
    box = isinstance(space, spaces.Box) and space.shape == (12,)
    goal = goal_conditioned and set(space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    if not (box or goal):
        raise ValueError(
            f"{wrapper} needs the (12,) Box observation of Underactuated2R-v0 "
            "or the Dict observation of Underactuated2RGoal-v0"
        )
    return goal_conditioned


class EncoderQuantization(_Perturbation):
    """Incremental encoders on both joints: angles read in whole counts, speeds differenced from them or true.

    Each angle reads ``floor(theta / q) * q`` with ``q = 2 pi / counts``: an incremental
    encoder reports the last count edge it has passed, so the reading is never above the
    angle and up to one count below it. The errors in the observation are derived from
    the read angles, as a controller computing them from its encoder would.

    ``differenced_speeds``:

    - ``True``: the backward difference of the read angles over ``dt``, the way a
      board without tachometers gives them; 0 at reset, where there is no earlier reading
      (the env starts at rest). It takes values in multiples of ``q / dt``.
    - ``False``: the plant's speeds (a tachometer), untouched.

    Reported speeds saturate like the env's. ``info["perturbation"]["encoder"]`` holds the
    counts read (``counts``, integers, of the unwrapped angles), the read ``angles`` (rad)
    and the reported ``speeds`` (rad/s). The encoder draws nothing, so it needs no seed.

    It reads the plant (``info["state"]``), so it must sit below ``ObservationNoise`` and
    ``ObservationDelay`` (as ``apply_perturbations`` puts it): a later noise or delay then
    acts on the encoder's readings, as on a real loop. Built on top of either, it raises.
    """

    key = "encoder"

    def __init__(self, env: gym.Env, counts: int = 4096, differenced_speeds: bool = True) -> None:
        super().__init__(env)
        self._goal_conditioned = _observation_kind(env, "EncoderQuantization")
        self.counts = integer("encoder counts (per turn)", counts, low=4, high=10**9)
        if not isinstance(differenced_speeds, (bool, np.bool_)):
            raise ValueError(f"differenced_speeds must be True or False, got {differenced_speeds!r}")
        self.differenced_speeds = bool(differenced_speeds)
        self.speeds = "difference" if self.differenced_speeds else "true"
        inner = env
        while isinstance(inner, gym.Wrapper):
            if isinstance(inner, (ObservationNoise, ObservationDelay)):
                raise ValueError(
                    f"EncoderQuantization reads the plant's angles, so it must wrap the env below {type(inner).__name__}, "
                    "not above it (apply_perturbations stacks them in that order)"
                )
            inner = inner.env
        self.quantum = 2.0 * math.pi / self.counts
        self._previous = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        return self._read(obs, info, first=True)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._read(obs, info, first=False)
        return obs, reward, terminated, truncated, info

    def _read(self, obs: Any, info: dict[str, Any], *, first: bool) -> tuple[Any, dict[str, Any]]:
        state = np.asarray(info["state"], dtype=np.float64)
        counts = np.floor(state[:2] / self.quantum)
        angles = counts * self.quantum
        if self.speeds == "true":
            speeds = state[2:].copy()
        elif first:
            speeds = np.zeros(2)
        else:
            # Counts of the unwrapped angles: a turn through +-pi is no jump of 2 pi in the difference.
            speeds = (counts - self._previous) * self.quantum / self.base.dt
        self._previous = counts
        limit = self.base.max_speed
        speeds = np.clip(speeds, -limit, limit)
        self._report(info, {"counts": counts.astype(np.int64), "angles": angles, "speeds": speeds})
        arm = np.array(
            [
                math.cos(angles[0]),
                math.sin(angles[0]),
                math.cos(angles[1]),
                math.sin(angles[1]),
                speeds[0] / self.base.speed_scale,
                speeds[1] / self.base.speed_scale,
            ]
        )
        if self._goal_conditioned:
            read = arm.astype(np.float32)
            return {**obs, "observation": read, "achieved_goal": read.copy()}, info
        out = np.asarray(obs, dtype=np.float64).copy()
        out[:6] = arm
        target = self.base.target
        for j in range(2):
            error = (target[j] - angles[j] + math.pi) % (2.0 * math.pi) - math.pi
            out[10 + j] = error / math.pi
        return out.astype(np.float32), info


class ObservationNoise(_Perturbation):
    """Gaussian measurement noise: ``angle_sigma`` (rad) on both angles, ``speed_sigma`` (rad/s) on both speeds.

    The noise corrupts the observation the policy sees (angles, speeds and the errors
    derived from the angles, consistently, as one noisy encoder reading would); the
    noisy speeds saturate like the env's. ``info["perturbation"]["observation_noise"]``
    holds the noise drawn this step.
    """

    key = "observation_noise"

    def __init__(self, env: gym.Env, angle_sigma: float = 0.0, speed_sigma: float = 0.0) -> None:
        super().__init__(env)
        space = env.observation_space
        self._goal_conditioned = isinstance(space, spaces.Dict)
        box = isinstance(space, spaces.Box) and space.shape == (12,)
        goal = self._goal_conditioned and set(space.spaces) == {"observation", "achieved_goal", "desired_goal"}
        if not (box or goal):
            raise ValueError(
                "ObservationNoise needs the (12,) Box observation of Underactuated2R-v0 "
                "or the Dict observation of Underactuated2RGoal-v0"
            )
        self.angle_sigma = _check_number("angle_sigma (rad)", angle_sigma, 0.0, math.pi)
        self.speed_sigma = _check_number("speed_sigma (rad/s)", speed_sigma, 0.0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._reseed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return self._corrupt(obs, info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._corrupt(obs, info)
        return obs, reward, terminated, truncated, info

    def _corrupt(self, obs: Any, info: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        rng = self.rng
        angle_noise = rng.normal(0.0, self.angle_sigma, 2) if self.angle_sigma > 0 else np.zeros(2)
        speed_noise = rng.normal(0.0, self.speed_sigma, 2) if self.speed_sigma > 0 else np.zeros(2)
        self._report(info, {"angle_noise": angle_noise, "speed_noise": speed_noise})
        if self._goal_conditioned:
            # The measured arm state is both what the policy sees and the goal it has achieved.
            arm = self._corrupt_arm(np.asarray(obs["observation"], dtype=np.float64), angle_noise, speed_noise)
            noisy = arm.astype(np.float32)
            return {**obs, "observation": noisy, "achieved_goal": noisy.copy()}, info
        x = np.asarray(obs, dtype=np.float64)
        out = x.copy()
        out[:6] = self._corrupt_arm(x[:6], angle_noise, speed_noise)
        for j in range(2):
            # The error is target - angle, so the angle's noise enters it with the opposite sign.
            error = x[10 + j] * math.pi - angle_noise[j]
            out[10 + j] = ((error + math.pi) % (2.0 * math.pi) - math.pi) / math.pi
        return out.astype(np.float32), info

    def _corrupt_arm(
        self, x: NDArray[np.float64], angle_noise: NDArray[np.float64], speed_noise: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Noisy ``[cos q1, sin q1, cos q2, sin q2, dq1 / scale, dq2 / scale]``; speeds saturate like the env's."""
        out = x.copy()
        for j, (c, s) in enumerate(((0, 1), (2, 3))):
            theta = math.atan2(x[s], x[c]) + angle_noise[j]
            out[c], out[s] = math.cos(theta), math.sin(theta)
        limit = self.base.max_speed / self.base.speed_scale
        out[4:6] = np.clip(x[4:6] + speed_noise / self.base.speed_scale, -limit, limit)
        return out


class ActionNoise(_Perturbation):
    """Gaussian torque noise of ``torque_sigma`` (N m) added to the commanded torque before saturation."""

    key = "action_noise"

    def __init__(self, env: gym.Env, torque_sigma: float = 0.0) -> None:
        super().__init__(env)
        self.torque_sigma = _check_number("torque_sigma (N m)", torque_sigma, 0.0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._reseed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._report(info, {"torque_noise": 0.0})

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = _action_value(action)  # bad input fails here, with the env's message
        noise = float(self.rng.normal(0.0, self.torque_sigma)) if self.torque_sigma > 0 else 0.0
        noisy = np.array([a + noise / self.base.torque_limit], dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(noisy)
        return obs, reward, terminated, truncated, self._report(info, {"torque_noise": noise})


class ActuatorLag(_Perturbation):
    """First-order actuator: ``applied_k = applied_{k-1} + alpha (command_k - applied_{k-1})``.

    Give either ``time_constant`` (s), with ``alpha = 1 - exp(-dt / time_constant)`` (the
    exact discretisation of a first-order lag at the control rate), or ``responsiveness``
    ``alpha`` in (0, 1] directly (1 = no lag). The command is saturated to [-1, 1] first, as
    a drive saturates its setpoint; ``info["action_clipped"]`` reports it. The actuator
    starts at rest (zero torque) every episode.
    """

    key = "actuator_lag"

    def __init__(self, env: gym.Env, time_constant: float | None = None, responsiveness: float | None = None) -> None:
        super().__init__(env)
        if (time_constant is None) == (responsiveness is None):
            raise ValueError("ActuatorLag needs exactly one of time_constant (s, >= 0) or responsiveness (0, 1]")
        if time_constant is not None:
            tc = _check_number("time_constant (s)", time_constant, 0.0)
            self.alpha = 1.0 if tc == 0 else 1.0 - math.exp(-self.base.dt / tc)
        else:
            self.alpha = _check_number("responsiveness", responsiveness, 0.0, 1.0, low_open=True)
        self.applied = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self.applied = 0.0
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._report(info, {"applied_action": 0.0, "alpha": self.alpha})

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        a = _action_value(action)
        command = min(max(a, -1.0), 1.0)
        self.applied += self.alpha * (command - self.applied)
        obs, reward, terminated, truncated, info = self.env.step(np.array([self.applied], dtype=np.float32))
        info["action_clipped"] = bool(info["action_clipped"] or command != a)
        return (
            obs,
            reward,
            terminated,
            truncated,
            self._report(info, {"applied_action": self.applied, "alpha": self.alpha}),
        )


class ActionDelay(_Perturbation):
    """The plant receives the action commanded ``steps`` control steps earlier; zero torque before that."""

    key = "action_delay"

    def __init__(self, env: gym.Env, steps: int = 0) -> None:
        super().__init__(env)
        self.steps = _check_steps("action delay steps", steps)
        self._queue: collections.deque[NDArray[np.float32]] = collections.deque()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._queue = collections.deque(np.zeros(1, dtype=np.float32) for _ in range(self.steps))
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._report(info, {"steps": self.steps, "applied_action": 0.0})

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        # Validate now: a bad action must fail at the step it is given, not ``steps`` later.
        self._queue.append(np.array([_action_value(action)], dtype=np.float32))
        applied = self._queue.popleft()
        obs, reward, terminated, truncated, info = self.env.step(applied)
        return (
            obs,
            reward,
            terminated,
            truncated,
            self._report(info, {"steps": self.steps, "applied_action": float(applied[0])}),
        )


class ObservationDelay(_Perturbation):
    """The policy sees the observation of ``steps`` control steps ago; the first one is repeated at the start."""

    key = "observation_delay"

    def __init__(self, env: gym.Env, steps: int = 0) -> None:
        super().__init__(env)
        self.steps = _check_steps("observation delay steps", steps)
        self._queue: collections.deque[Any] = collections.deque()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        # The arm starts at rest, so the first reading is also what a sensor would have shown before it.
        self._queue = collections.deque([obs] * (self.steps + 1), maxlen=self.steps + 1)
        return self._queue[0], self._report(info, {"steps": self.steps})

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._queue.append(obs)
        return self._queue[0], reward, terminated, truncated, self._report(info, {"steps": self.steps})


class Disturbance(_Perturbation):
    """An external torque on joint 1 or 2 (the passive one) for part of each episode.

    Args:
        joint: 1 or 2.
        magnitude: ``kind="step"``: the torque (N m), held from ``start`` for ``duration``
            (default: to the end of the episode). ``kind="impulse"``: the angular impulse
            (N m s), delivered over one control step as ``magnitude / dt``.
        start: time (s) at which it begins; a whole number of control steps is used.
        duration: step length (s); ignored for an impulse.
        magnitude and start may each be ``(low, high)``: drawn uniformly every episode
        from the wrapper's seeded generator.

    The torque is a generalised force on the joint coordinate; on joint 2 it acts between the links,
    so it leaves the total angular momentum about the base unchanged.
    """

    key = "disturbance"

    def __init__(
        self,
        env: gym.Env,
        joint: int = 2,
        magnitude: float | tuple[float, float] = 0.0,
        start: float | tuple[float, float] = 0.0,
        duration: float | None = None,
        kind: str = "step",
    ) -> None:
        super().__init__(env)
        if joint not in (1, 2) or isinstance(joint, bool):
            raise ValueError(f"disturbance joint must be 1 or 2, got {joint!r}")
        if kind not in ("step", "impulse"):
            raise ValueError(f"disturbance kind must be 'step' or 'impulse', got {kind!r}")
        self.joint, self.kind = int(joint), kind
        self.magnitude = self._range("magnitude", magnitude, -math.inf)
        self.start = self._range("start (s)", start, 0.0)
        if duration is not None:
            _check_number("duration (s)", duration, 0.0, low_open=True)
        self.duration = None if duration is None else float(duration)
        self._episode_magnitude, self._start_step, self._n_steps, self._k = 0.0, 0, 0, 0

    @staticmethod
    def _range(name: str, value: Any, low: float) -> tuple[float, float]:
        pair = tuple(value) if isinstance(value, (tuple, list)) else (value, value)
        if len(pair) != 2:
            raise ValueError(f"disturbance {name} must be a number or (low, high), got {value!r}")
        lo, hi = (_check_number(f"disturbance {name}", v, low) for v in pair)
        if hi < lo:
            raise ValueError(f"disturbance {name} needs low <= high, got {value!r}")
        return lo, hi

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        rng = self._reseed(seed)
        draw = [float(rng.uniform(lo, hi)) if hi > lo else lo for lo, hi in (self.magnitude, self.start)]
        self._episode_magnitude = draw[0]
        dt = self.base.dt
        self._start_step = round(draw[1] / dt)
        if self.kind == "impulse":
            self._n_steps = 1
        else:
            self._n_steps = 2**62 if self.duration is None else max(1, round(self.duration / dt))
        self._k = 0
        self.base.set_external_torque()
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._info(info, 0.0)

    def _torque_now(self) -> float:
        if not self._start_step <= self._k < self._start_step + self._n_steps:
            return 0.0
        return self._episode_magnitude / self.base.dt if self.kind == "impulse" else self._episode_magnitude

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        torque = self._torque_now()
        if self.joint == 1:
            self.base.set_external_torque(torque, 0.0)
        else:
            self.base.set_external_torque(0.0, torque)
        try:
            obs, reward, terminated, truncated, info = self.env.step(action)
        finally:
            self.base.set_external_torque()  # never leak into a step this wrapper did not schedule
        self._k += 1
        return obs, reward, terminated, truncated, self._info(info, torque)

    def _info(self, info: dict[str, Any], torque: float) -> dict[str, Any]:
        return self._report(
            info,
            {
                "joint": self.joint,
                "kind": self.kind,
                "torque": torque,
                "magnitude": self._episode_magnitude,
                "start": self._start_step * self.base.dt,
            },
        )


def apply_perturbations(
    env: gym.Env,
    *,
    scales: Mapping[str, float | tuple[float, float]] | None = None,
    values: Mapping[str, float | tuple[float, float]] | None = None,
    angle_sigma: float = 0.0,
    speed_sigma: float = 0.0,
    torque_sigma: float = 0.0,
    time_constant: float | None = None,
    responsiveness: float | None = None,
    action_delay: int = 0,
    observation_delay: int = 0,
    disturbance: Mapping[str, Any] | None = None,
    encoder_counts: int = 0,
    encoder_differenced_speeds: bool = True,
) -> gym.Env:
    """Wrap ``env`` with the perturbations asked for, in the order of a real loop; none asked for: ``env`` itself.

    Innermost first: the plant (``DomainRandomization``, ``Disturbance``), the
    actuator (``ActuatorLag``, then ``ActionNoise``, then the transport delay
    ``ActionDelay``), the sensor (``EncoderQuantization``, then ``ObservationNoise``, then
    ``ObservationDelay``). ``disturbance`` holds ``Disturbance``'s arguments;
    ``encoder_counts`` (0: no encoder, else >= 4 counts per turn) and
    ``encoder_differenced_speeds`` are ``EncoderQuantization``'s. The encoder comes first on the sensor side because it is the
    transducer: noise then corrupts its readings and a delay holds them back.
    """
    encoder_counts = integer("encoder_counts (0: no encoder)", encoder_counts, low=0, high=10**9)
    if scales or values:
        env = DomainRandomization(env, scales=scales, values=values)
    if disturbance:
        env = Disturbance(env, **dict(disturbance))
    if time_constant is not None or responsiveness is not None:
        env = ActuatorLag(env, time_constant=time_constant, responsiveness=responsiveness)
    if torque_sigma:
        env = ActionNoise(env, torque_sigma)
    if action_delay:
        env = ActionDelay(env, action_delay)
    if encoder_counts:
        env = EncoderQuantization(env, encoder_counts, encoder_differenced_speeds)
    if angle_sigma or speed_sigma:
        env = ObservationNoise(env, angle_sigma, speed_sigma)
    if observation_delay:
        env = ObservationDelay(env, observation_delay)
    return env


def realistic_rig(
    env: gym.Env,
    *,
    counts: int = 4096,
    differenced_speeds: bool = True,
    delay_steps: int = 3,
    b2: float = 1e-3,
    coulomb2: float = 1e-3,
    mass_scale: float = 1.05,
    torque_sigma: float = 0.0,
) -> gym.Env:
    """A bench arm's imperfections at once, stacked in a real loop's order by ``apply_perturbations``.

    The plant carries passive-bearing friction (``b2`` N m s/rad, ``coulomb2`` N m) and a
    passive link ``mass_scale`` times heavier than nominal (``DomainRandomization`` with
    fixed values, so ``env.unwrapped.params`` is the rig's arm after each reset); the
    actuator adds Gaussian torque noise ``torque_sigma`` (N m) and a transport delay of
    ``delay_steps`` control steps (30 ms at the default ``dt``); the sensors are
    ``counts``-count encoders with speeds differenced from them (``differenced_speeds``).
    The defaults are the combined condition of the project's rig benchmark. A controller
    must be given the nominal model (``params=``), not the env's.
    """
    values = {"b2": finite("b2", b2, low=0.0), "coulomb2": finite("coulomb2", coulomb2, low=0.0)}
    scales = {"m2": _check_number("mass_scale", mass_scale, 0.0, low_open=True)}
    return apply_perturbations(
        env,
        scales=scales,
        values={name: value for name, value in values.items() if value > 0},
        torque_sigma=torque_sigma,
        action_delay=integer("delay_steps", delay_steps, low=0),
        encoder_counts=counts,
        encoder_differenced_speeds=differenced_speeds,
    )
