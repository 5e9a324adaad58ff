"""Underactuated2R-v0: a horizontal planar 2R arm whose second joint swings freely."""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from underactuated2r import model
from underactuated2r._validate import choice, finite, finite_array, nonnegative, positive
from underactuated2r.metrics import POS_TOL, VEL_TOL, success_from_errors
from underactuated2r.model import ArmParameters
from underactuated2r.tasks import DEFAULT_MAX_ERROR, DEFAULT_SINGULAR_MARGIN, TaskDistribution, distance_to_singular

__all__ = [
    "OBSERVATION_NAMES",
    "REWARD_TYPES",
    "Underactuated2REnv",
    "Underactuated2RGoalEnv",
    "UniformBox",
    "decode_observation",
    "target_features",
    "write_observations",
]

#: The rewards of ``reward_type`` (see the env's Rewards section).
REWARD_TYPES = ("quadratic", "log", "sparse")
_PARAMETER_NAMES = tuple(f.name for f in dataclasses.fields(ArmParameters))
_RESET_OPTION_KEYS = frozenset({"initial_state", "target", "allow_singular"})
OBSERVATION_NAMES = (
    "cos_theta1", "sin_theta1", "cos_theta2", "sin_theta2",
    "dtheta1_scaled", "dtheta2_scaled",
    "cos_theta1_target", "sin_theta1_target", "cos_theta2_target", "sin_theta2_target",
    "error1_over_pi", "error2_over_pi",
)  # fmt: skip


class Underactuated2REnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """
    ## Description

    A horizontal planar arm of two links, with no gravity (it moves in a horizontal
    plane). Joint 1, at the base, is driven by a torque; joint 2, between the links, is
    passive and swings freely. The goal is to bring the arm from rest at one
    configuration to rest at a target configuration. This is the system of the seed
    paper "Characteristics analysis and stabilization of a planar 2R underactuated
    manipulator": its linearisation at rest is not controllable, it is not small-time
    locally controllable, not flat and not nilpotentizable, so no smooth static feedback
    stabilises it. The dynamics are the paper's Eq. (1), integrated by RK4 with the
    torque held over each control step (see ``underactuated2r.model``).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the torque on joint 1 as a fraction of
    ``torque_limit`` (N m). Finite actions outside [-1, 1] are clipped and
    ``info["action_clipped"]`` is True; NaN, inf or a wrong shape raise ``ValueError``.

    ## Observation Space

    ``Box(float32, (12,))``, Markov for goal reaching:

    | index | observation                              | range |
    |-------|------------------------------------------|-------|
    | 0, 1  | cos theta1, sin theta1                   | [-1, 1] |
    | 2, 3  | cos theta2, sin theta2                   | [-1, 1] |
    | 4, 5  | dtheta1 / speed_scale, dtheta2 / speed_scale, saturated at +-max_speed / speed_scale | |
    | 6, 7  | cos, sin of the target theta1d           | [-1, 1] |
    | 8, 9  | cos, sin of the target theta2d           | [-1, 1] |
    | 10, 11| wrapped errors (theta_d - theta) / pi    | [-1, 1] |

    Only the observation saturates; the simulated speeds never do. The raw state is in
    ``info["state"]``.

    ``Underactuated2RGoal-v0`` (``Underactuated2RGoalEnv``) is the same arm with a
    ``Dict`` observation in the gymnasium-robotics convention, for ``HerReplayBuffer``.

    ## Rewards

    Per step, chosen by ``reward_type`` (``e`` the wrapped joint errors in rad, speeds in
    rad/s, ``a`` the clipped action):

    * ``"quadratic"`` (default), dense: ``-(position_weight * (e1^2 + e2^2) +
      velocity_weight * (dtheta1^2 + dtheta2^2) + torque_weight * a^2) + success_bonus *
      is_success``. Defaults 1.0, 0.01, 0.001 and 0.0.
    * ``"log"``, dense and shaped for precision: ``-log(1 + d) - torque_weight * a^2 +
      success_bonus * is_success`` with ``d = |e| / pos_tol + |dtheta| / vel_tol`` the
      distance in units of the success tolerance, so that halving a small error earns as
      much as halving a large one.
    * ``"sparse"``: ``is_success - 1`` (0 inside the tolerance, -1 outside), the
      convention of hindsight experience replay; the weights are unused.

    ``set_tolerance(pos_tol, vel_tol)`` changes the success tolerance of a live env (a
    training curriculum); the metric of the project's tables stays 0.01 rad, 0.05 rad/s.

    ## Starting State

    Both the initial configuration and the target are at rest. The target's theta1d is
    uniform on [-pi, pi), theta2d uniform on [-pi, pi) outside the band of half-width
    ``singular_margin`` (0.2 rad) around theta2 = k pi/2, where the paper's analysis
    breaks down. The initial angles are the target minus errors uniform on
    [-max_error, max_error] (1 rad), redrawn until the initial theta2 is also outside the
    band. ``reset(options={"initial_state": [...], "target": [...]})`` sets a task
    exactly (a 2-element initial state means at rest); a missing key is drawn as above.
    A target inside the band raises ``ValueError`` unless ``allow_singular=True`` is
    passed in the options, which warns instead.

    ## Episode End

    Truncation after 1000 steps (10 s at the default ``dt``) through ``TimeLimit``.
    Termination only if ``terminate_on_success=True`` (default False: the arm must
    also hold the target, which is what the convergence-time metric measures).

    ## Information

    ``state`` [theta1, theta2, dtheta1, dtheta2], ``target`` [theta1d, theta2d],
    ``error`` [e1, e2] (wrapped), ``time`` (s), ``torque`` (N m, as applied),
    ``action_clipped`` (bool) and ``is_success`` (the shared metric:
    |e_i| <= pos_tol and |dtheta_i| <= vel_tol).

    ## Arguments

    ``gym.make("Underactuated2R-v0", **kwargs)`` accepts:

    * every field of ``underactuated2r.model.ArmParameters`` (``m1, m2, l1, l2,
      lc1, lc2, I1, I2, b1, b2, coulomb2, coulomb_velocity``), or a whole ``params``;
    * ``dt`` (0.01 s) control step; ``substeps`` (8) RK4 substeps per step;
    * ``torque_limit`` (5.0 N m);
    * ``reward_type`` (``"quadratic"``, ``"log"`` or ``"sparse"``) and
      ``position_weight, velocity_weight, torque_weight, success_bonus``: reward;
    * ``max_error`` (1.0 rad), ``max_error_joint2`` (None: same as ``max_error``),
      ``singular_margin`` (0.2 rad): task distribution;
    * ``pos_tol`` (0.01 rad), ``vel_tol`` (0.05 rad/s): success tolerance;
    * ``terminate_on_success`` (False);
    * ``speed_scale`` (10 rad/s), ``max_speed`` (100 rad/s): observation scaling;
    * ``render_mode``: None, ``"rgb_array"`` or ``"human"`` (needs pygame).

    ## Perturbations

    Off by default. Model mismatch and passive-joint friction are the physical kwargs
    above (``b2``, ``coulomb2``); the rest (domain randomisation, measurement and torque
    noise, actuator lag, action and observation delay, disturbance torques on either
    joint) are seeded wrappers in ``underactuated2r.envs.perturbations``, which use
    ``set_params`` and ``set_external_torque``. Friction too stiff for RK4 at the
    chosen ``dt`` / ``substeps`` raises ``ValueError``.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        params: ArmParameters | None = None,
        dt: float = 0.01,
        substeps: int = 8,
        torque_limit: float = 5.0,
        position_weight: float = 1.0,
        velocity_weight: float = 0.01,
        torque_weight: float = 0.001,
        success_bonus: float = 0.0,
        reward_type: str = "quadratic",
        max_error: float = DEFAULT_MAX_ERROR,
        max_error_joint2: float | None = None,
        singular_margin: float = DEFAULT_SINGULAR_MARGIN,
        pos_tol: float = POS_TOL,
        vel_tol: float = VEL_TOL,
        terminate_on_success: bool = False,
        speed_scale: float = 10.0,
        max_speed: float = 100.0,
        **physical_parameters: float,
    ) -> None:
        unknown = set(physical_parameters) - set(_PARAMETER_NAMES)
        if unknown:
            raise ValueError(
                f"Underactuated2R-v0: unknown argument(s) {sorted(unknown)}; physical ones are {_PARAMETER_NAMES}"
            )
        if params is not None and not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        self.params = (params or ArmParameters()).replace(**physical_parameters)
        model.validate_integration(dt, substeps)
        model.validate_friction_stiffness(self.params, dt, substeps)
        self.dt, self.substeps = float(dt), int(substeps)
        self.torque_limit = positive("torque_limit", torque_limit)
        self.position_weight = nonnegative("position_weight", position_weight)
        self.velocity_weight = nonnegative("velocity_weight", velocity_weight)
        self.torque_weight = nonnegative("torque_weight", torque_weight)
        self.success_bonus = nonnegative("success_bonus", success_bonus)
        self.reward_type = choice("reward_type", reward_type, REWARD_TYPES)
        self.task_distribution = TaskDistribution(max_error, singular_margin, max_error_joint2)
        self.pos_tol = positive("pos_tol", pos_tol)
        self.vel_tol = positive("vel_tol", vel_tol)
        self.terminate_on_success = bool(terminate_on_success)
        self.speed_scale = positive("speed_scale", speed_scale)
        self.max_speed = positive("max_speed", max_speed)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        self.action_space = UniformBox(-1.0, 1.0, (1,), np.float32)
        obs_speed = self.max_speed / self.speed_scale
        high = np.array([1, 1, 1, 1, obs_speed, obs_speed, 1, 1, 1, 1, 1, 1], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)

        self._coefficients = self.params.coefficients()
        self._state = np.zeros(4)
        self._next_state = np.zeros(4)
        self._target = np.zeros(2)
        self._target_features = target_features(self._target)
        self._time = 0.0
        self._steps = 0
        self._last_torque = 0.0
        # None on the default path: the step then runs the plain torque-on-joint-1 kernel.
        self._external_torque: tuple[float, float] | None = None
        self._renderer: Any = None

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        initial, target = self.task_from_options(options, self.np_random)
        self._state[:] = initial
        self._target[:] = target
        self._target_features = target_features(self._target)
        self._time = 0.0
        self._steps = 0
        self._last_torque = 0.0
        obs, info = self._observe(False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = _action_value(action)
        clipped = a > 1.0 or a < -1.0
        if clipped:
            a = 1.0 if a > 1.0 else -1.0
        torque = a * self.torque_limit
        if self._external_torque is None:
            model.step_into(self._coefficients, self._state, torque, self.dt, self.substeps, self._next_state)
        else:
            ext1, ext2 = self._external_torque
            model.step_into(
                self._coefficients, self._state, torque + ext1, self.dt, self.substeps, self._next_state, ext2
            )
        if not (math.isfinite(self._next_state[2]) and math.isfinite(self._next_state[3])):
            raise RuntimeError(f"integration diverged from state {self._state.tolist()} under torque {torque}")
        self._state, self._next_state = self._next_state, self._state
        self._steps += 1
        self._time = self._steps * self.dt
        self._last_torque = torque
        obs, info = self._observe(clipped)
        success = info["is_success"]
        reward = self.reward(info["error"][0], info["error"][1], self._state[2], self._state[3], a, success)
        terminated = self.terminate_on_success and success
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, False, info

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make"
            )
            return None
        from underactuated2r.envs.rendering import ArmRenderer

        if self._renderer is None:
            self._renderer = ArmRenderer(
                self.params, human=self.render_mode == "human", fps=self.metadata["render_fps"]
            )
        frame = self._renderer.draw(self._state, self._target, self._last_torque / self.torque_limit)
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def reward(self, e1: Any, e2: Any, dq1: Any, dq2: Any, action: Any, success: Any) -> Any:
        """The documented reward of ``reward_type``; floats or arrays (the vector env calls it batched)."""
        if self.reward_type == "sparse":
            return np.asarray(success, dtype=np.float64) - 1.0
        if self.reward_type == "log":
            distance = np.hypot(e1, e2) / self.pos_tol + np.hypot(dq1, dq2) / self.vel_tol
            cost = np.log1p(distance) + self.torque_weight * action * action
        else:
            cost = (
                self.position_weight * (e1 * e1 + e2 * e2)
                + self.velocity_weight * (dq1 * dq1 + dq2 * dq2)
                + self.torque_weight * action * action
            )
        return -cost + self.success_bonus * success

    def set_tolerance(self, pos_tol: float, vel_tol: float) -> None:
        """Change the success tolerance (rad, rad/s) from the next step on: ``is_success``, termination, reward."""
        checked = positive("pos_tol", pos_tol), positive("vel_tol", vel_tol)
        self.pos_tol, self.vel_tol = checked

    # ------------------------------------------------------------ perturbations
    def set_params(self, params: ArmParameters) -> None:
        """Replace the plant's physical parameters (domain randomisation); takes effect at the next step."""
        if not isinstance(params, ArmParameters):
            raise ValueError(f"params must be an ArmParameters, got {type(params).__name__}")
        model.validate_friction_stiffness(params, self.dt, self.substeps)
        self.params = params
        self._coefficients = params.coefficients()
        if self._renderer is not None:  # the drawing uses the link lengths
            self._renderer.close()
            self._renderer = None

    def set_external_torque(self, joint1: float = 0.0, joint2: float = 0.0) -> None:
        """A disturbance torque (N m) on each joint, added to the actuator's and held until changed.

        ``info["torque"]`` stays the actuator's torque. ``set_external_torque()`` (both
        zero) restores the default, fastest step.
        """
        values = []
        for name, value in (("joint1", joint1), ("joint2", joint2)):
            values.append(finite(f"external torque {name} (N m)", value))
        self._external_torque = None if values == [0.0, 0.0] else (values[0], values[1])

    @property
    def external_torque(self) -> tuple[float, float]:
        return (0.0, 0.0) if self._external_torque is None else self._external_torque

    # ------------------------------------------------------------ accessors
    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the raw state [theta1, theta2, dtheta1, dtheta2]."""
        return self._state.copy()

    @property
    def target(self) -> NDArray[np.float64]:
        return self._target.copy()

    # -------------------------------------------------------------- helpers
    def _observe(self, clipped: bool) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs = np.empty(12, dtype=np.float32)
        error = np.empty(2)
        _write_observation(
            self._state, self._target, self._target_features, self.speed_scale, self.max_speed, obs, error
        )
        e1, e2 = error
        info = {
            "state": self._state.copy(),
            "target": self._target.copy(),
            "error": error,
            "time": self._time,
            "torque": self._last_torque,
            "action_clipped": clipped,
            "is_success": bool(success_from_errors(e1, e2, self._state[2], self._state[3], self.pos_tol, self.vel_tol)),
        }
        return obs, info

    def task_from_options(
        self, options: dict[str, Any] | None, rng: np.random.Generator
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Validate ``reset`` options and return ``(initial_state, target)``, drawing missing parts from ``rng``."""
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise ValueError(f"reset options must be a dict, got {type(options).__name__}")
        unknown = set(options) - _RESET_OPTION_KEYS
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {sorted(_RESET_OPTION_KEYS)}")
        allow_singular = bool(options.get("allow_singular", False))
        margin = self.task_distribution.singular_margin
        if "target" in options:
            target = finite_array("target", options["target"], sizes=(2,)).copy()
            if distance_to_singular(target[1]) < margin:
                message = (
                    f"target theta2 = {target[1]:.4f} rad lies within singular_margin = {margin} rad of the singular "
                    "set theta2 = k*pi/2; allowed: distance to k*pi/2 >= singular_margin"
                )
                if not allow_singular:
                    raise ValueError(message + " (pass allow_singular=True to override)")
                warnings.warn(message, stacklevel=3)
        else:
            target = self.task_distribution.sample_target(rng)
        if "initial_state" in options:
            initial = finite_array("initial_state", options["initial_state"], sizes=(2, 4)).copy()
            if initial.size == 2:
                initial = np.concatenate([initial, [0.0, 0.0]])
            if np.any(np.abs(initial[2:]) > self.max_speed):
                raise ValueError(f"initial_state speeds must lie in [-{self.max_speed}, {self.max_speed}] rad/s")
        else:
            initial = self.task_distribution.sample_initial(rng, target)
        return initial, target


class Underactuated2RGoalEnv(Underactuated2REnv):
    """Underactuated2RGoal-v0: Underactuated2R-v0 with a goal-conditioned ``Dict`` observation.

    ``observation`` and ``achieved_goal`` are ``[cos q1, sin q1, cos q2, sin q2,
    dq1 / speed_scale, dq2 / speed_scale]``; ``desired_goal`` is the target's cos/sin with
    zero speeds (rest). The reward is ``compute_reward``: the documented reward
    without its torque term, so that hindsight relabelling needs only the goals.
    Arguments, start, end and info are those of Underactuated2R-v0.
    """

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__(render_mode, **kwargs)
        arm = spaces.Box(self.observation_space.low[:6], self.observation_space.high[:6], dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": arm, "achieved_goal": arm, "desired_goal": arm})

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:  # type: ignore[override]
        obs, info = super().reset(seed=seed, options=options)
        return self._goal_observation(obs), info

    def step(self, action: Any) -> tuple[dict[str, NDArray[np.float32]], float, bool, bool, dict[str, Any]]:  # type: ignore[override]
        obs, _, terminated, truncated, info = super().step(action)
        goal_obs = self._goal_observation(obs)
        reward = float(self._goal_reward(goal_obs["achieved_goal"], goal_obs["desired_goal"]))
        return goal_obs, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Vectorised over leading axes, as ``HerReplayBuffer`` calls it."""
        return self._goal_reward(achieved_goal, desired_goal)

    def _goal_reward(self, achieved_goal: Any, desired_goal: Any) -> Any:
        a = np.asarray(achieved_goal, dtype=np.float64)
        d = np.asarray(desired_goal, dtype=np.float64)
        e1 = np.arctan2(d[..., 1] * a[..., 0] - d[..., 0] * a[..., 1], d[..., 0] * a[..., 0] + d[..., 1] * a[..., 1])
        e2 = np.arctan2(d[..., 3] * a[..., 2] - d[..., 2] * a[..., 3], d[..., 2] * a[..., 2] + d[..., 3] * a[..., 3])
        dq1 = (a[..., 4] - d[..., 4]) * self.speed_scale
        dq2 = (a[..., 5] - d[..., 5]) * self.speed_scale
        success = success_from_errors(e1, e2, dq1, dq2, self.pos_tol, self.vel_tol)
        return self.reward(e1, e2, dq1, dq2, 0.0, success)

    def _goal_observation(self, obs: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        desired = np.zeros(6, dtype=np.float32)
        desired[:4] = obs[6:10]
        return {"observation": obs[:6].copy(), "achieved_goal": obs[:6].copy(), "desired_goal": desired}


class UniformBox(spaces.Box):
    """A bounded float ``Box`` whose ``sample`` skips ``Box``'s generic interval bookkeeping.

    It draws exactly what ``Box.sample`` draws for a fully bounded float box (one
    ``np_random.uniform`` call), several times faster; anything else defers to ``Box``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._uniform = self.dtype.kind == "f" and self.is_bounded("both")
        # Scalar bounds when all coordinates share them: numpy's uniform is much faster with scalars.
        same = self._uniform and np.all(self.low == self.low.flat[0]) and np.all(self.high == self.high.flat[0])
        self._bounds = (float(self.low.flat[0]), float(self.high.flat[0])) if same else (self.low, self.high)

    def sample(self, mask: None = None, probability: None = None) -> NDArray[Any]:
        if self._uniform and mask is None and probability is None:
            return self.np_random.uniform(self._bounds[0], self._bounds[1], self.shape).astype(self.dtype)
        return super().sample(mask, probability)


def target_features(target: NDArray[np.float64]) -> NDArray[np.float32]:
    """Observation entries 6-9, ``cos t1, sin t1, cos t2, sin t2``: fixed for an episode, so set at reset."""
    t1, t2 = float(target[0]), float(target[1])
    return np.array([math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)], dtype=np.float32)


def decode_observation(
    observation: ArrayLike, speed_scale: float = 10.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Recover ``state = [theta1, theta2, dtheta1, dtheta2]`` and ``target = [theta1d, theta2d]``.

    The inverse of the observation layout (``OBSERVATION_NAMES``), up to its float32
    rounding and speed saturation; angles come back in ``(-pi, pi]``.
    """
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape != (len(OBSERVATION_NAMES),):
        raise ValueError(f"observation must have shape ({len(OBSERVATION_NAMES)},), got {obs.shape}")
    state = np.array(
        [
            math.atan2(obs[1], obs[0]),
            math.atan2(obs[3], obs[2]),
            obs[4] * speed_scale,
            obs[5] * speed_scale,
        ]
    )
    target = np.array([math.atan2(obs[7], obs[6]), math.atan2(obs[9], obs[8])])
    return state, target


@numba.njit(cache=True, inline="always")
def _observation_row(
    state: NDArray[np.float64], target: NDArray[np.float64], features: NDArray[np.float32],
    speed_scale: float, max_speed: float, obs: NDArray[np.float32], error: NDArray[np.float64],
) -> None:  # fmt: skip
    q1, q2 = state[0], state[1]
    e1 = (target[0] - q1 + math.pi) % (2.0 * math.pi) - math.pi
    e2 = (target[1] - q2 + math.pi) % (2.0 * math.pi) - math.pi
    obs[0], obs[1], obs[2], obs[3] = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    obs[4] = min(max(state[2], -max_speed), max_speed) / speed_scale
    obs[5] = min(max(state[3], -max_speed), max_speed) / speed_scale
    obs[6], obs[7], obs[8], obs[9] = features[0], features[1], features[2], features[3]
    obs[10], obs[11] = e1 / math.pi, e2 / math.pi
    error[0], error[1] = e1, e2


@numba.njit(cache=True)
def _write_observation(
    state: NDArray[np.float64], target: NDArray[np.float64], features: NDArray[np.float32],
    speed_scale: float, max_speed: float, obs: NDArray[np.float32], error: NDArray[np.float64],
) -> None:  # fmt: skip
    _observation_row(state, target, features, speed_scale, max_speed, obs, error)


@numba.njit(cache=True)
def write_observations(
    states: NDArray[np.float64], targets: NDArray[np.float64], features: NDArray[np.float32],
    speed_scale: float, max_speed: float, obs: NDArray[np.float32], errors: NDArray[np.float64],
) -> None:  # fmt: skip
    """Batched observations ``(N, 12)`` and wrapped errors ``(N, 2)``: the same arithmetic as one env.

    ``features`` ``(N, 4)`` are the targets' ``target_features``.
    """
    for i in range(states.shape[0]):
        _observation_row(states[i], targets[i], features[i], speed_scale, max_speed, obs[i], errors[i])


def _action_value(action: Any) -> float:
    try:
        arr = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be a numeric array of shape (1,), got {action!r}") from exc
    if arr.shape != (1,):
        raise ValueError(f"action must have shape (1,), got shape {arr.shape}")
    value = float(arr[0])
    if not math.isfinite(value):
        raise ValueError(f"action must be finite (nominal range [-1, 1]), got {value}")
    return value
