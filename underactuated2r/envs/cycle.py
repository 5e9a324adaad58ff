"""Underactuated2RCycle-v0, learned iterative steering: one decision per steering cycle, and its torque-level wrapper.

``Underactuated2RCycleEnv`` asks its policy for the joint-1 acceleration polynomial of a
whole cycle; ``CycleExecutor`` is the fixed execution code that turns that decision
into torques; ``CyclePolicy`` runs any cycle-level policy on ``Underactuated2R-v0`` one
torque per call, through the same ``CycleExecutor``, so both envs see the same policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from underactuated2r._validate import finite_array, integer, nonnegative, positive
from underactuated2r.envs.underactuated2r import OBSERVATION_NAMES, Underactuated2REnv, UniformBox, decode_observation
from underactuated2r.metrics import wrap_angle
from underactuated2r.model import ArmParameters, rollout_acceleration_polynomial_zoh
from underactuated2r.model.rollouts import basis_matrix

__all__ = [
    "CYCLE_ARGUMENTS",
    "DEFAULT_COEFFICIENT_SCALE",
    "CycleCommand",
    "CycleExecutor",
    "CyclePolicy",
    "Underactuated2RCycleEnv",
    "split_cycle_kwargs",
]

FloatArray = NDArray[np.float64]

#: Normalised coefficient at ``|action| = 1``; see "Action Space" in ``Underactuated2RCycleEnv``.
DEFAULT_COEFFICIENT_SCALE = 1500.0
#: The constructor arguments of the cycle env that its plant, ``Underactuated2R-v0``, does not take.
CYCLE_ARGUMENTS = (
    "period", "n_basis", "coefficient_scale", "end_speed_weight", "joint1_to_target", "joint1_corrections",
)  # fmt: skip


def split_cycle_kwargs(kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split cycle-env keyword arguments into ``(cycle arguments, plant arguments)``."""
    cycle = {k: v for k, v in kwargs.items() if k in CYCLE_ARGUMENTS}
    plant = {k: v for k, v in kwargs.items() if k not in CYCLE_ARGUMENTS}
    return cycle, plant


@dataclass(frozen=True)
class CycleCommand:
    """One cycle's execution: the nominal plan from the observed start and the actions that execute it.

    Attributes:
        states: planned states ``(n + 1, 4)`` on the nominal model.
        torques: the computed torques ``(n,)`` (N m), before clipping.
        actions: the normalised torque actions ``(n, 1)`` float32 for ``Underactuated2R-v0``, clipped to [-1, 1].
        clipped: ``(n,)``, True where the computed torque exceeded the torque limit or was not finite.
        action_clipped: True when the coefficient action lay outside [-1, 1] and was clipped.
    """

    states: FloatArray
    torques: FloatArray
    actions: NDArray[np.float32]
    clipped: NDArray[np.bool_]
    action_clipped: bool

    @property
    def peak_torque(self) -> float:
        """The largest computed (requested) torque magnitude of the cycle (N m); inf if the plan diverged."""
        return _peak(self.torques)

    @property
    def clipped_steps(self) -> int:
        return int(np.count_nonzero(self.clipped))


def _peak(torques: FloatArray) -> float:
    return float(np.max(np.abs(np.where(np.isfinite(torques), torques, np.inf))))


class CycleExecutor:
    """The fixed execution code of a cycle-level policy: coefficients and observation to torque actions.

    From the state decoded from the cycle-start observation, the joint-1 acceleration
    ``u(s) = basis(s) . (action * coefficient_scale) / period^2`` is executed on the
    nominal model (computed torque held over each control step, RK4 with the plant's
    substeps: ``rollout_acceleration_polynomial_zoh``). Its torques, divided by the
    torque limit, clipped to [-1, 1] and rounded to float32, are the plant's actions.
    Where the nominal rollout itself diverges (far outside the torque budget) the torque
    is not finite: the action is then 0, counted as clipped. There is no feedback:
    between decisions the cycle runs open loop. Planning from the observation rather
    than the exact state is what lets ``CyclePolicy`` do the same on
    ``Underactuated2R-v0``, where a policy sees only the observation.

    Args:
        params: the nominal model.
        dt: control step (s); substeps: RK4 substeps per step.
        torque_limit: N m.
        speed_scale: the observation's speed scale (rad/s).
        period: cycle period (s), a whole number of control steps.
        n_basis: number of basis polynomials ``K``.
        coefficient_scale: normalised coefficient at ``|action| = 1``.
        joint1_to_target: when True the action has ``n_basis - 2`` coordinates in the
            polynomials that leave joint 1's end state unchanged, and the executor adds
            the least-norm coefficients that bring joint 1 to its target at rest (see
            "Action Space" of ``Underactuated2RCycleEnv``).
        joint1_corrections: with ``joint1_to_target``, how many times the nominal plan is
            rolled out again after adding the joint-1 coefficients that cancel its
            simulated joint-1 miss (0 to 10; see "Execution" of ``Underactuated2RCycleEnv``).
    """

    def __init__(
        self,
        params: ArmParameters,
        dt: float,
        substeps: int,
        torque_limit: float,
        speed_scale: float,
        period: float,
        n_basis: int,
        coefficient_scale: float,
        joint1_to_target: bool = False,
        joint1_corrections: int = 0,
    ) -> None:
        self.params = params
        self.dt, self.substeps = float(dt), int(substeps)
        self.torque_limit = positive("torque_limit", torque_limit)
        self.speed_scale = positive("speed_scale", speed_scale)
        self.period = positive("period", period)
        self.n_steps = round(self.period / self.dt)
        if self.n_steps < 1 or abs(self.n_steps * self.dt - self.period) > 1e-9 * max(1.0, self.period):
            raise ValueError(
                f"period must be a positive whole number of control steps dt = {self.dt} s, got {period!r}"
            )
        self.n_basis = integer("n_basis", n_basis, low=1, high=16)
        self.coefficient_scale = positive("coefficient_scale", coefficient_scale)
        self._basis = basis_matrix(self.n_basis) / self.period**2
        if not isinstance(joint1_to_target, (bool, np.bool_)):
            raise ValueError(f"joint1_to_target must be True or False, got {joint1_to_target!r}")
        self.joint1_to_target = bool(joint1_to_target)
        if self.joint1_to_target and self.n_basis < 3:
            raise ValueError(f"n_basis must be >= 3 with joint1_to_target=True, got {self.n_basis}")
        # Joint 1's end state is linear in the coefficients when its acceleration is the
        # held midpoint sample u_k of each control step: dq1(T) = dq1(0) + dt sum u_k and
        # q1(T) = q1(0) + T dq1(0) + dt^2 sum (n - k - 1/2) u_k.
        midpoints = (np.arange(self.n_steps) + 0.5) / self.n_steps
        samples = np.vander(midpoints, self.n_basis + 2, increasing=True) @ self._basis.T
        self.joint1_map = np.stack(
            [self.dt * samples.sum(axis=0), self.dt**2 * (self.n_steps - 0.5 - np.arange(self.n_steps)) @ samples]
        )
        _, _, rows = np.linalg.svd(self.joint1_map)
        self.null_space = rows[2:].T.copy()
        self.joint1_inverse = np.linalg.pinv(self.joint1_map)
        self.action_dim = self.n_basis - 2 if self.joint1_to_target else self.n_basis
        self.joint1_corrections = integer("joint1_corrections", joint1_corrections, low=0, high=10)
        if self.joint1_corrections and not self.joint1_to_target:
            raise ValueError("joint1_corrections needs joint1_to_target=True")

    def coefficients(
        self, action: Any, state: ArrayLike | None = None, target: ArrayLike | None = None
    ) -> tuple[FloatArray, bool]:
        """The basis coefficients ``a`` of an action, and whether the action was clipped to [-1, 1].

        With ``joint1_to_target`` the cycle-start ``state`` and the ``target`` are needed.
        """
        v = finite_array("action", action, shape=(self.action_dim,))
        clipped = bool(np.any(np.abs(v) > 1.0))
        v = np.clip(v, -1.0, 1.0) * self.coefficient_scale
        if not self.joint1_to_target:
            return v, clipped
        if state is None or target is None:
            raise ValueError("state and target are needed with joint1_to_target=True")
        return self.joint1_coefficients(state, target) + self.null_space @ v, clipped

    def joint1_coefficients(self, state: ArrayLike, target: ArrayLike) -> FloatArray:
        """The least-norm coefficients that bring joint 1 from ``state`` to rest at its (wrapped) target."""
        x = np.asarray(state, dtype=np.float64)
        error1 = float(wrap_angle(float(np.asarray(target, dtype=np.float64)[0]) - x[0]))
        change = np.array([-x[2], error1 - self.period * x[2]])
        return self.joint1_inverse @ change

    def command(self, observation: Any, action: Any) -> CycleCommand:
        """Plan and clip one cycle from ``observation`` (the 12 standard features) under ``action``."""
        obs = finite_array("observation", observation, shape=(len(OBSERVATION_NAMES),))
        state, target = decode_observation(obs, self.speed_scale)
        a, action_clipped = self.coefficients(action, state, target)
        states, torques = rollout_acceleration_polynomial_zoh(
            self.params, state, a @ self._basis, self.period, self.dt, self.substeps
        )
        for _ in range(self.joint1_corrections):
            end = states[-1]
            if not np.all(np.isfinite(end)):
                break
            miss = np.array([-end[2], wrap_angle(float(np.asarray(target)[0]) - end[0])])
            a = a + self.joint1_inverse @ miss
            states, torques = rollout_acceleration_polynomial_zoh(
                self.params, state, a @ self._basis, self.period, self.dt, self.substeps
            )
        valid = np.isfinite(torques)
        normalised = np.where(valid, torques, 0.0) / self.torque_limit
        actions = np.clip(normalised, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        clipped = ~valid | (np.abs(np.where(valid, torques, 0.0)) > self.torque_limit)
        return CycleCommand(states, torques, actions, clipped, action_clipped)


class Underactuated2RCycleEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """
    ## Description

    Learned iterative steering: the arm of ``Underactuated2R-v0`` with one decision per
    steering cycle. The policy chooses the joint-1 acceleration polynomial of the whole
    cycle, from the paper's input class (``u(0) = u(T) = 0``, so the torque is continuous
    from cycle to cycle), in the same basis as the expert's planner. The env executes it
    on its plant, a standard ``Underactuated2REnv``, at the standard ``dt`` and
    substeps, by computed torque from the nominal model, clipped to the torque limit.

    ## Action Space

    ``Box(-1, 1, (n_basis,), float32)``: normalised coefficients. The joint-1
    acceleration over the cycle is ``u(s) = sum_k a_k s (1 - s) P_k(2 s - 1) / T^2``,
    ``s = t / T``, with ``a = action * coefficient_scale`` (``P_k`` Legendre,
    ``underactuated2r.model.rollouts.basis_matrix``): exactly the expert planner's
    input. Finite actions outside [-1, 1] are clipped (``info["action_clipped"]``);
    NaN, inf or a wrong shape raise ``ValueError``.

    With ``joint1_to_target=True`` the action is ``Box(-1, 1, (n_basis - 2,))``, the
    coordinates ``v`` in an orthonormal basis ``N`` of the polynomials that leave joint
    1's end position and speed unchanged, and ``a = a_1(x, target) + N v *
    coefficient_scale``. ``a_1`` is the least-norm coefficient vector that brings joint 1
    from the cycle-start state to rest at its wrapped target at the cycle end, a fixed
    linear map of ``(dtheta1, e1)`` (``CycleExecutor.joint1_coefficients``; computed for
    the held midpoint acceleration of each control step, so the executed joint 1 lands
    within the discretisation error of the zero-order hold). Joint 1 is actuated: this
    leaves the policy only the passive joint, whose end state depends on ``v`` at second
    order (through the Lie bracket of the drift and input fields), which makes the
    policy's errors cost far less.

    ``coefficient_scale`` (1500) was measured on the expert's warm-start library (1333
    rest-to-rest solutions over ``theta2(0)`` and errors up to 1 rad, nominal arm): the
    largest ``|a_k|`` of the solutions whose peak torque fits 5 N m at ``T = 1`` s is
    1442, so the box contains all of them; and one coefficient alone at ``|action| = 1``
    needs 5 to 18 N m at ``T = 1`` s (from rest at ``theta2 = 1`` rad), so the box spans the torque budget without
    being mostly infeasible. A median library solution has ``max |action|`` of about 0.26.

    ## Execution

    At the cycle start the state is decoded from the observation the policy sees
    (float32 features: ``underactuated2r.envs.underactuated2r.decode_observation``). The
    plan is rolled out on the nominal model (``params`` and the physical kwargs at
    construction): the computed torque ``torque_for_acceleration(x_k, u((k + 1/2) / n))``
    held over each of the ``n = T / dt`` control steps, RK4 with the plant's
    ``substeps`` (``underactuated2r.model.rollout_acceleration_polynomial_zoh``). Each
    torque is divided by ``torque_limit``, clipped to [-1, 1] and sent to the plant as its
    float32 action; there is no feedback inside a cycle. Where the nominal rollout itself
    diverges (prescribed motions far outside the torque budget, e.g. large actions at a
    short period) its torques are not finite: those steps apply zero torque and count
    as clipped, and ``peak_torque`` is inf.

    The computed torque is held over each control step, so joint 1's realised
    acceleration drifts from ``u`` within the step; with ``joint1_to_target`` the landing
    map ``a_1`` ignores that drift. For the full-size maneuvers that steer the passive
    joint near the target (peak torques of 1 to 5 N m) joint 1 then misses its target by
    1e-2 to 7e-2 rad, more than the success tolerance. With ``joint1_corrections=k`` the
    executor rolls the nominal plan out ``k`` more times, each time adding
    ``joint1_inverse @ (-dtheta1(T), e1(T))``, the joint-1 coefficients that cancel the
    simulated miss: a fixed number of forward simulations of the policy's own plan, no
    search. Three corrections land joint 1 within about 1e-4 rad. ``CycleExecutor`` is this code,
    and ``CyclePolicy`` runs it on ``Underactuated2R-v0`` so that the trajectories of the
    two envs are identical.

    ## Observation Space

    ``Box(float32, (12,))``: the standard env's 12 features at the cycle start
    (``underactuated2r.envs.underactuated2r.OBSERVATION_NAMES``).

    ## Rewards

    At the end of each cycle, ``-(sqrt(e1^2 + e2^2) + end_speed_weight *
    sqrt(dtheta1^2 + dtheta2^2)) + success_bonus * is_success``, with ``e`` the wrapped
    joint errors (rad) and the speeds (rad/s) at the cycle end.
    ``end_speed_weight`` defaults to ``pos_tol / vel_tol`` (0.2 s), which weighs the
    success tolerance's position and speed bounds equally; ``success_bonus`` is the
    standard env's (default 0).

    ## Starting State

    That of ``Underactuated2R-v0``; ``reset`` takes the same ``options``
    (``initial_state``, ``target``, ``allow_singular``) and seeds the plant.

    ## Episode End

    Truncation after 10 cycles (``underactuated2r.CYCLE_MAX_EPISODE_STEPS``; 10 s at the default period)
    through ``TimeLimit``. With ``terminate_on_success=True`` the cycle stops and the
    episode terminates at the first control step that is a success, as in the standard
    env; by default (False) the arm must hold the target: a zero action from rest keeps
    it at rest.

    ## Information

    The plant's information at the cycle end (``state``, ``target``, ``error``,
    ``time``, ``is_success`` from the shared metrics), and for the cycle: ``states``
    ``(n, 4)`` after each control step, ``torques`` ``(n,)`` as applied (N m),
    ``planned_torques`` ``(n,)`` as computed, ``peak_torque`` (largest computed
    ``|torque|``), ``clipped_steps`` (steps whose computed torque exceeded the limit)
    and ``action_clipped``.

    ## Arguments

    ``gym.make("Underactuated2RCycle-v0", **kwargs)`` accepts every argument of
    ``Underactuated2R-v0`` (``params`` and the physical fields, ``dt``, ``substeps``,
    ``torque_limit``, tolerances, task distribution, ``terminate_on_success``,
    observation scaling, ``render_mode``), and:

    * ``period`` (1.0 s): the cycle period ``T``;
    * ``n_basis`` (8): number of coefficients ``K``, 1 to 16;
    * ``coefficient_scale`` (1500): normalised coefficient at ``|action| = 1``;
    * ``end_speed_weight`` (``pos_tol / vel_tol``, s): reward weight of the end speeds;
    * ``joint1_to_target`` (False): the action parameterisation above;
    * ``joint1_corrections`` (0): joint-1 landing corrections, see "Execution".

    ## Period handling

    The period is fixed per env and must be a whole number of control steps (else
    ``ValueError``); it is not stretched per cycle as the expert's is. The coefficients
    live in normalised time: without friction, the path a given action traces does not
    depend on ``T``, and its torques scale as ``1 / T^2``. A longer period thus makes the
    same action cheaper and slower. A policy is trained at one period, which ``config.yml``
    of a cycle-level agent records; at another period ``T`` its observed speeds, scaled by
    ``T / T_trained``, are those of the maneuver it was trained on, so it steers a slower
    copy of it, up to the control-step discretisation (``benchmarks/loop_periods.py``
    measures the loop policies so). With a non-default period the
    episode still has 10 cycles; pass ``max_episode_steps`` to ``gym.make`` to change that.

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        period: float = 1.0,
        n_basis: int = 8,
        coefficient_scale: float = DEFAULT_COEFFICIENT_SCALE,
        end_speed_weight: float | None = None,
        joint1_to_target: bool = False,
        joint1_corrections: int = 0,
        **plant_kwargs: Any,
    ) -> None:
        self.plant = Underactuated2REnv(render_mode, **plant_kwargs)
        self.render_mode = render_mode
        self.executor = CycleExecutor(
            self.plant.params, self.plant.dt, self.plant.substeps, self.plant.torque_limit,
            self.plant.speed_scale, period, n_basis, coefficient_scale, joint1_to_target, joint1_corrections,
        )  # fmt: skip
        if end_speed_weight is None:
            self.end_speed_weight = self.plant.pos_tol / self.plant.vel_tol
        else:
            self.end_speed_weight = nonnegative("end_speed_weight", end_speed_weight)
        self.action_space = UniformBox(-1.0, 1.0, (self.executor.action_dim,), np.float32)
        self.observation_space = spaces.Box(
            self.plant.observation_space.low, self.plant.observation_space.high, dtype=np.float32
        )
        self._observation = np.zeros(len(OBSERVATION_NAMES), dtype=np.float32)

    @property
    def period(self) -> float:
        return self.executor.period

    @property
    def n_basis(self) -> int:
        return self.executor.n_basis

    @property
    def coefficient_scale(self) -> float:
        return self.executor.coefficient_scale

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.plant.reset(seed=seed, options=options)
        self._observation = obs
        return obs.copy(), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        command = self.executor.command(self._observation, action)  # raises before the plant moves
        n = command.torques.size
        states, torques = np.empty((n, 4)), np.empty(n)
        obs, terminated, info, done = self._observation, False, {}, 0
        for k in range(n):
            obs, _, terminated, _, info = self.plant.step(command.actions[k])
            states[k], torques[k] = info["state"], info["torque"]
            done = k + 1
            if terminated:
                break
        self._observation = obs
        e1, e2 = info["error"]
        dq1, dq2 = info["state"][2:]
        reward = -(np.hypot(e1, e2) + self.end_speed_weight * np.hypot(dq1, dq2))
        reward += self.plant.success_bonus * info["is_success"]
        info.update(
            states=states[:done],
            torques=torques[:done],
            planned_torques=command.torques[:done],
            peak_torque=_peak(command.torques[:done]),
            clipped_steps=int(np.count_nonzero(command.clipped[:done])),
            action_clipped=command.action_clipped,
        )
        del info["torque"]
        return obs.copy(), float(reward), bool(terminated), False, info

    def render(self) -> NDArray[np.uint8] | None:
        return self.plant.render()

    def close(self) -> None:
        self.plant.close()


class CyclePolicy:
    """A cycle-level policy run on ``Underactuated2R-v0``: one normalised torque per call, a ``Policy``.

    At phase 0 of each cycle it asks ``inner`` (anything with SB3's ``predict`` on the
    cycle env's observation) for the coefficients, and plans the cycle with
    ``executor``, the cycle env's own execution code; then it returns the cycle's
    actions one per call, float32 of shape ``(1,)`` (``(1, 1)`` for a ``(1, 12)``
    observation). The phase is the policy state: ``predict`` returns it (control steps
    done in the current cycle) and ``episode_start`` or ``reset()`` sets it back to 0.
    The phase is kept inside the object, so one ``CyclePolicy`` drives one env.

    Args:
        inner: the cycle-level policy; ``inner.reset()`` is called too when it has one.
        executor: ``Underactuated2RCycleEnv(...).executor`` for the cycle env it was trained on.
    """

    def __init__(self, inner: Any, executor: CycleExecutor) -> None:
        if not hasattr(inner, "predict"):
            raise ValueError(f"inner must have SB3's predict, got {type(inner).__name__}")
        if not isinstance(executor, CycleExecutor):
            raise ValueError(f"executor must be a CycleExecutor, got {type(executor).__name__}")
        self.inner, self.executor = inner, executor
        self.reset()

    @classmethod
    def from_env_kwargs(cls, inner: Any, env_kwargs: dict[str, Any] | None = None) -> CyclePolicy:
        """The wrapper for a policy trained on ``gym.make("Underactuated2RCycle-v0", **env_kwargs)``."""
        env = Underactuated2RCycleEnv(**dict(env_kwargs or {}))
        env.close()
        return cls(inner, env.executor)

    def reset(self) -> None:
        """Forget the episode: the next ``predict`` starts a cycle."""
        if hasattr(self.inner, "reset") and hasattr(self, "_command"):
            self.inner.reset()
        self._command: CycleCommand | None = None
        self._phase = 0
        self._inner_state: Any = None
        self._first_cycle = True
        self.diagnostics: dict[str, Any] = {"cycles": 0, "clipped_steps": 0, "peak_torque": 0.0}

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[NDArray[np.float32], int]:
        obs = np.asarray(observation)
        batched = obs.ndim == 2
        if batched:
            if obs.shape[0] != 1:
                raise ValueError(f"CyclePolicy is stateful and drives one env; got a batch of {obs.shape[0]}")
            obs = obs[0]
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        if self._command is None or self._phase == self._command.torques.size:
            action, self._inner_state = self.inner.predict(
                obs, state=self._inner_state, episode_start=np.array([self._first_cycle]), deterministic=deterministic
            )
            self._first_cycle = False
            self._command = self.executor.command(obs, np.asarray(action).reshape(-1))
            self._phase = 0
            self.diagnostics["cycles"] += 1
            self.diagnostics["clipped_steps"] += self._command.clipped_steps
            self.diagnostics["peak_torque"] = max(self.diagnostics["peak_torque"], self._command.peak_torque)
        torque_action = self._command.actions[self._phase].copy()
        self._phase += 1
        return (torque_action[None] if batched else torque_action), self._phase
