"""A cycle-level SB3 policy trained by gradients through a differentiable rollout of the steering cycle.

    python baselines/cycle_gradient.py --seeds 0 1 2 3 4 --jobs 3   # the matrix: baselines/models/apg_cycle/seed<k>
    python baselines/cycle_gradient.py --quick                      # smoke sizes, into a scratch folder

The policy is the actor of an SB3 ``PPO("MlpPolicy", cycle_env)`` on
``Underactuated2RCycle-v0`` with ``joint1_to_target=True``: from the cycle-start
observation it chooses the ``n_basis - 2`` coordinates of the joint-1 acceleration
polynomial that steer the passive joint, while the env's fixed execution code takes
joint 1 to its target at rest. Its features extractor, ``SteeringFeatures``, appends the
error's direction and ``sqrt``/``log`` of its size to the 12 standard features.

Training needs no teacher and no solver (``--bc`` adds a teacher, see below). Each
iteration executes one cycle as the env does (computed torque on the nominal model, held
over each control step, RK4, torque clipped) in a torch float64 rollout with one RK4
substep, for a batch of cycle-start states, and descends the gradient of

    mean log(d_end + floor) + torque_weight * mean relu(|tau| / limit - margin)^2
                            + action_weight * mean relu(|action| - 1)^2,

``d = sqrt(e1^2 + e2^2 + (w dtheta1)^2 + (w dtheta2)^2)`` at the cycle end (``w =
pos_tol / vel_tol``, the cycle env's reward weight). The logarithm weighs halving a
small error as much as halving a large one, which is what iterating the cycle needs.
The states come from the task distribution (at rest) and, refreshed as training goes,
from the cycle starts the current policy itself reaches in a 10-cycle episode
(on-policy states, as in DAgger, with the objective instead of a teacher). Learning
curves and the final agent run the env's exact execution (nominal plan, clipped plant,
its 8 substeps).

``--bc`` first regresses the policy on the expert's one-cycle solutions at rest tasks
(``imitation.Teacher``, errors shrunk log-uniformly down to 0.003 of the distribution's),
projected onto the action coordinates, then anchors the gradient phase to them with a
weight that decays to zero.

Tasks come from ``TaskDistribution`` with generators seeded below ``EVALUATION_SEED``
(10 000); the learning curve uses ``random_suite(200, seed=1000)``. Each seed saves a
checkpoint every ``checkpoint_every`` iterations and a rerun resumes from it.
The folder it writes is what ``SB3Agent.load`` loads: ``model.zip``, ``config.yml``
(``level: cycle``), ``evaluations.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import resource
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO

from underactuated2r._provenance import git_commit
from underactuated2r.envs.cycle import Underactuated2RCycleEnv
from underactuated2r.evaluation.features import LoopFeatures, SteeringFeatures
from underactuated2r.model._kernels import _A, _B, _B1, _B2, _C2, _D, _VC
from underactuated2r.tasks import EVALUATION_SEED, TaskDistribution, random_suite

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "baselines" / "models"
ENV_KWARGS: dict[str, Any] = {"period": 1.0, "n_basis": 8, "coefficient_scale": 1500.0, "joint1_to_target": True}
#: The loop formulation (``baselines/loop_steering.py``): joint 1 landed exactly, a period with torque headroom.
LOOP_ENV_KWARGS: dict[str, Any] = {**ENV_KWARGS, "period": 1.25, "joint1_corrections": 3}
DEV_SUITE_SEED = 1000
#: Seeds of the training-task generators: ``TASK_SEED_BASE + 100 * seed + refresh % 100``, in [3000, 6000).
TASK_SEED_BASE = 3000
#: Training seeds are below this, so that task and label generators stay disjoint and below 10 000.
MAX_SEEDS = 30
CYCLES_PER_EPISODE = 10
TOLERANCES = ((0.35, 1.0), (0.1, 0.2), (0.05, 0.1), (0.01, 0.05))


@dataclass
class Hyperparameters:
    net_arch: tuple[int, ...] = (256, 256, 256)
    learning_rate: float = 1e-3
    final_learning_rate: float = 5e-5
    batch: int = 256
    iterations: int = 3000
    min_error_scale: float = 1.0
    label_tasks: int = 0
    bc_iterations: int = 0
    anchor_weight: float = 0.0
    anchor_iterations: int = 2000
    pool: int = 30000
    refresh_every: int = 100
    refresh_tasks: int = 512
    train_substeps: int = 1
    floor: float = 1e-4
    torque_margin: float = 0.9
    torque_weight: float = 10.0
    action_weight: float = 10.0
    grad_clip: float = 1.0
    formulation: str = "steering"
    dev_tasks: int = 200
    evaluate_every: int = 500
    checkpoint_every: int = 250

    @classmethod
    def quick(cls) -> Hyperparameters:
        return cls(batch=32, iterations=6, pool=400, refresh_every=3, refresh_tasks=16, dev_tasks=4,
                   evaluate_every=3, checkpoint_every=3, label_tasks=8, bc_iterations=5,
                   anchor_iterations=3)  # fmt: skip


#: The ``--bc`` variant: expert labels at rest tasks with errors shrunk down to 0.003 of the distribution's.
WITH_EXPERT_LABELS: dict[str, Any] = {
    "label_tasks": 6000, "bc_iterations": 3000, "anchor_weight": 1.0, "min_error_scale": 0.003, "iterations": 4000,
}  # fmt: skip
#: The ``--loop`` variant (``baselines/loop_labels.py``): labels on one branch of full-size loops, joint 1 landed exactly.
LOOP_VARIANT: dict[str, Any] = {
    "formulation": "loop", "label_tasks": 4000, "bc_iterations": 3000, "anchor_weight": 1.0, "anchor_iterations": 1000,
    "min_error_scale": 0.003, "iterations": 1500,
}  # fmt: skip


def env_kwargs_for(hp: Hyperparameters) -> dict[str, Any]:
    """The cycle env of a formulation: ``ENV_KWARGS`` ("steering") or ``LOOP_ENV_KWARGS`` ("loop")."""
    if hp.formulation not in ("steering", "loop"):
        raise ValueError(f"formulation must be 'steering' or 'loop', got {hp.formulation!r}")
    return dict(LOOP_ENV_KWARGS if hp.formulation == "loop" else ENV_KWARGS)


def cycles_per_episode(cycle: TorchCycle) -> int:
    """The whole cycles in the standard env's 10 s episode (``CYCLES_PER_EPISODE`` at the default 1 s period)."""
    return max(1, int(CYCLES_PER_EPISODE * 1.0 / cycle.period + 1e-9))


class TorchCycle:
    """The cycle env's execution in torch float64: the same plan, torques, clipping and RK4 as ``CycleExecutor``."""

    def __init__(self, env: Underactuated2RCycleEnv) -> None:
        executor, plant = env.executor, env.plant
        self.p = plant.params.coefficients()
        self.dt, self.n = executor.dt, executor.n_steps
        self.period, self.scale = executor.period, executor.coefficient_scale
        self.torque_limit, self.speed_scale, self.max_speed = plant.torque_limit, plant.speed_scale, plant.max_speed
        self.end_speed_weight = env.end_speed_weight
        self.pos_tol, self.vel_tol = plant.pos_tol, plant.vel_tol
        midpoints = (np.arange(self.n) + 0.5) / self.n
        samples = np.vander(midpoints, executor.n_basis + 2, increasing=True) @ executor._basis.T  # (n, K)
        self.samples = torch.tensor(samples)
        self.null_space = torch.tensor(executor.null_space)
        self.joint1_inverse = torch.tensor(executor.joint1_inverse)
        self.corrections = executor.joint1_corrections

    def _terms(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        p = self.p
        s2, c2 = torch.sin(x[:, 1]), torch.cos(x[:, 1])
        dq1, dq2 = x[:, 2], x[:, 3]
        m11 = p[_A] + 2.0 * p[_B] * c2
        m12 = p[_D] + p[_B] * c2
        h1 = -p[_B] * s2 * (2.0 * dq1 * dq2 + dq2 * dq2) + p[_B1] * dq1
        h2 = p[_B] * s2 * dq1 * dq1 + p[_B2] * dq2 + p[_C2] * torch.tanh(dq2 / p[_VC])
        return m11, m12, h1, h2

    def derivative(self, x: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        m11, m12, h1, h2 = self._terms(x)
        d = self.p[_D]
        ddq1 = (d * (tau - h1) + m12 * h2) / (m11 * d - m12 * m12)
        ddq2 = -(h2 + m12 * ddq1) / d
        return torch.stack([x[:, 2], x[:, 3], ddq1, ddq2], dim=1)

    def torque(self, x: torch.Tensor, ddq1: torch.Tensor) -> torch.Tensor:
        m11, m12, h1, h2 = self._terms(x)
        ddq2 = -(m12 * ddq1 + h2) / self.p[_D]
        return m11 * ddq1 + m12 * ddq2 + h1

    def step(self, x: torch.Tensor, tau: torch.Tensor, substeps: int) -> torch.Tensor:
        h = self.dt / substeps
        for _ in range(substeps):
            k1 = self.derivative(x, tau)
            k2 = self.derivative(x + 0.5 * h * k1, tau)
            k3 = self.derivative(x + 0.5 * h * k2, tau)
            k4 = self.derivative(x + h * k3, tau)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def coefficients(self, x: torch.Tensor, target: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        error1 = wrap(target[:, 0] - x[:, 0])
        change = torch.stack([-x[:, 2], error1 - self.period * x[:, 2]], dim=1)
        return change @ self.joint1_inverse.T + (action * self.scale) @ self.null_space.T

    @torch.no_grad()
    def joint1_landing(self, x: torch.Tensor, target: torch.Tensor, a: torch.Tensor, substeps: int) -> torch.Tensor:
        """The coefficients after the executor's ``joint1_corrections`` (a constant offset for the gradient)."""
        for _ in range(self.corrections):
            u, end = a @ self.samples.T, x
            for k in range(self.n):
                end = self.step(end, self.torque(end, u[:, k]), substeps)
            miss = torch.stack([-end[:, 2], wrap(target[:, 0] - end[:, 0])], dim=1)
            ok = torch.isfinite(miss).all(dim=1, keepdim=True)
            a = torch.where(ok, a + miss @ self.joint1_inverse.T, a)
        return a

    def run(
        self, x: torch.Tensor, target: torch.Tensor, action: torch.Tensor, substeps: int, exact: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One cycle from ``x`` ``(B, 4)``: (end state, planned torques ``(B, n)``, states ``(B, n + 1, 4)``).

        With ``exact`` the torques come from the nominal open-loop plan and the plant
        applies them clipped, as the env does; otherwise (for gradients) one rollout
        computes each torque at the current state and clips it.
        """
        a = self.coefficients(x, target, action.clamp(-1.0, 1.0))
        if self.corrections:
            a = a + (self.joint1_landing(x, target, a.detach(), substeps) - a.detach())
        u = a @ self.samples.T  # (B, n)
        limit = self.torque_limit
        planned, states = [], [x]
        nominal = x
        for k in range(self.n):
            tau = self.torque(nominal, u[:, k])
            planned.append(tau)
            if exact:
                nominal = self.step(nominal, tau, substeps)
                x = self.step(x, tau.clamp(-limit, limit), substeps)
            else:
                x = self.step(x, tau.clamp(-limit, limit), substeps)
                nominal = x
            states.append(x)
        return x, torch.stack(planned, dim=1), torch.stack(states, dim=1)

    def observation(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        speeds = x[:, 2:].clamp(-self.max_speed, self.max_speed) / self.speed_scale
        errors = wrap(target - x[:, :2]) / math.pi
        obs = torch.cat(
            [torch.cos(x[:, :1]), torch.sin(x[:, :1]), torch.cos(x[:, 1:2]), torch.sin(x[:, 1:2]), speeds,
             torch.cos(target[:, :1]), torch.sin(target[:, :1]), torch.cos(target[:, 1:2]), torch.sin(target[:, 1:2]),
             errors],
            dim=1,
        )  # fmt: skip
        return obs.float()

    def distance(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        e = wrap(target - x[:, :2])
        w = self.end_speed_weight
        return torch.sqrt((e**2).sum(dim=1) + w**2 * (x[:, 2:] ** 2).sum(dim=1) + 1e-20)

    def success(self, x: torch.Tensor, target: torch.Tensor, pos_tol: float, vel_tol: float) -> torch.Tensor:
        e = wrap(target - x[:, :2]).abs()
        return (e.max(dim=1).values <= pos_tol) & (x[:, 2:].abs().max(dim=1).values <= vel_tol)


def wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def make_policy(seed: int, hp: Hyperparameters) -> tuple[PPO, Underactuated2RCycleEnv]:
    env = Underactuated2RCycleEnv(**env_kwargs_for(hp))
    policy_kwargs = {
        "features_extractor_class": LoopFeatures if hp.formulation == "loop" else SteeringFeatures,
        "net_arch": {"pi": list(hp.net_arch), "vf": [64, 64]},
        "activation_fn": torch.nn.Tanh,
        "log_std_init": -4.0,
    }
    return PPO("MlpPolicy", env, policy_kwargs=policy_kwargs, seed=seed, device="cpu"), env


def deterministic_action(model: PPO, obs: torch.Tensor) -> torch.Tensor:
    return model.policy.get_distribution(obs).distribution.mean.double()


def tasks_tensor(n: int, seed: int, min_scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` tasks of ``TaskDistribution`` at rest; with ``min_scale < 1`` each one's errors shrink by a log-uniform factor.

    The shrunk tasks teach the policy the small errors it meets near convergence,
    before it converges well enough to visit them itself.
    """
    rng = np.random.default_rng(seed)
    dist = TaskDistribution()
    tasks = [dist.sample(rng) for _ in range(n)]
    x = torch.tensor([t.initial_state for t in tasks], dtype=torch.float64)
    target = torch.tensor([t.target for t in tasks], dtype=torch.float64)
    if min_scale < 1.0:
        factor = torch.tensor(10.0 ** rng.uniform(math.log10(min_scale), 0.0, n))
        x[:, :2] = target - factor[:, None] * wrap(target - x[:, :2])
    return x, target


#: Seeds of the label generators: ``LABEL_SEED_BASE + 100 * seed + worker``, in [6000, 9000).
LABEL_SEED_BASE = 6000


def _label_chunk(arguments: tuple[int, int, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Expert labels for ``n`` tasks of one generator: states, targets, normalised coefficients (NaN: none)."""
    import gymnasium as gym
    import imitation  # baselines/imitation.py: the expert as a cycle-level teacher

    n, seed, min_scale = arguments
    torch.set_num_threads(1)
    x, target = tasks_tensor(n, seed, min_scale)
    teacher = imitation.Teacher()
    env = gym.make("Underactuated2R-v0")
    labels = np.full((n, ENV_KWARGS["n_basis"]), np.nan)
    for i in range(n):
        obs, _ = env.reset(options={"initial_state": x[i].tolist(), "target": target[i].tolist()})
        label = teacher.expert_label(obs)
        if label is not None:
            labels[i] = label
    env.close()
    return x.numpy(), target.numpy(), labels


def expert_labels(n: int, seed: int, min_scale: float, path: Path, workers: int = 2) -> dict[str, torch.Tensor]:
    """The expert's cycle solutions at ``n`` rest tasks (errors shrunk as in ``tasks_tensor``), cached in ``path``.

    A label is the expert's least-effort one-cycle solution from that state (``imitation.Teacher.expert_label``);
    states where the expert stretches its period or finds no plan get none.
    """
    if not path.is_file():
        from multiprocessing import get_context

        chunks = [
            (n // workers + (i < n % workers), LABEL_SEED_BASE + 100 * seed + i, min_scale) for i in range(workers)
        ]
        with get_context("spawn").Pool(workers) as pool:
            parts = pool.map(_label_chunk, chunks)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path, **{k: np.concatenate([p[j] for p in parts]) for j, k in enumerate(("x", "target", "labels"))}
        )
    with np.load(path) as data:
        keep = np.isfinite(data["labels"]).all(axis=1)
        return {k: torch.tensor(data[k][keep], dtype=torch.float64) for k in ("x", "target", "labels")}


def loop_labels(cycle: TorchCycle, n: int, seed: int, min_scale: float, path: Path) -> dict[str, torch.Tensor]:
    """Branch-consistent labels (``baselines/loop_labels.py``) at ``n`` rest tasks, cached in ``path``.

    The loop family is the same for every seed and is cached beside the seed folders.
    """
    import loop_labels as ll

    if not path.is_file():
        family_path = path.parent.parent / "loop_family.pt"
        if family_path.is_file():
            saved = torch.load(family_path)
            family = ll.LoopFamily(saved["grid"], saved["loops"])
        else:
            family = ll.loop_family(cycle, verbose=True)
            family_path.parent.mkdir(parents=True, exist_ok=True)
            torch.save({"grid": family.grid, "loops": family.loops}, family_path)
        x, target = tasks_tensor(n, LABEL_SEED_BASE + 100 * seed, min_scale)
        v, valid = ll.continuation_labels(cycle, family, x, target)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, x=x.numpy(), target=target.numpy(), actions=v.numpy(), valid=valid.numpy())
    with np.load(path) as data:
        keep = data["valid"]
        return {k: torch.tensor(data[k][keep], dtype=torch.float64) for k in ("x", "target", "actions")}


def label_actions(cycle: TorchCycle, data: dict[str, torch.Tensor]) -> torch.Tensor:
    """The labels as actions of the ``joint1_to_target`` parameterisation: their part in the null space."""
    a1 = cycle.coefficients(
        data["x"], data["target"], torch.zeros(data["x"].shape[0], cycle.null_space.shape[1], dtype=torch.float64)
    )
    return ((data["labels"] * cycle.scale - a1) @ cycle.null_space) / cycle.scale


def episode(model: PPO, cycle: TorchCycle, x: torch.Tensor, target: torch.Tensor, substeps: int) -> dict[str, Any]:
    """Run the cycles of a 10 s episode exactly: the cycle-start states and the final state."""
    starts, peak = [], torch.zeros(x.shape[0], dtype=torch.float64)
    with torch.no_grad():
        for _ in range(cycles_per_episode(cycle)):
            starts.append(x)
            action = deterministic_action(model, cycle.observation(x, target))
            x, torques, _ = cycle.run(x, target, action, substeps, exact=True)
            ok = torch.isfinite(x).all(dim=1)
            x = torch.where(ok[:, None], x, starts[-1])
            peak = torch.maximum(peak, torques.abs().nan_to_num(math.inf).max(dim=1).values)
    return {"starts": torch.stack(starts, 1), "final": x, "peak": peak}


def dev_metrics(
    model: PPO, cycle: TorchCycle, dev: tuple[torch.Tensor, torch.Tensor], substeps: int = 8
) -> dict[str, float]:
    """Success at each tolerance and the median final error of exact 10 s episodes on the development tasks."""
    x0, target = dev
    out = episode(model, cycle, x0, target, substeps=substeps)
    final = out["final"]
    metrics = {
        f"dev_success_{p:g}rad": float(cycle.success(final, target, p, v).double().mean()) for p, v in TOLERANCES
    }
    metrics["dev_success_rate"] = metrics["dev_success_0.01rad"]
    metrics["dev_final_error_median"] = float(wrap(target - final[:, :2]).norm(dim=1).median())
    return metrics


class GradientSettings(Protocol):
    """The settings of the gradient stage that ``train`` here and ``loop_steering.train`` share."""

    floor: float
    torque_margin: float
    torque_weight: float
    action_weight: float
    refresh_tasks: int
    min_error_scale: float


def refresh_pool(
    model: PPO,
    cycle: TorchCycle,
    pool: tuple[torch.Tensor, torch.Tensor],
    task_seed: int,
    hp: GradientSettings,
    substeps: int,
    generator: torch.Generator,
) -> tuple[tuple[torch.Tensor, torch.Tensor], int]:
    """Swap a random part of the state pool for the cycle starts the policy reaches from fresh tasks.

    Returns the new pool, of the same size, and the number of cycles that were simulated.
    """
    x0, t0 = tasks_tensor(hp.refresh_tasks, task_seed, hp.min_error_scale)
    visited = episode(model, cycle, x0, t0, substeps)
    new_x = visited["starts"].reshape(-1, 4)
    new_target = t0[:, None].expand(-1, visited["starts"].shape[1], -1).reshape(-1, 2)
    pool_x, pool_target = pool
    keep = torch.randperm(pool_x.shape[0], generator=generator)[: pool_x.shape[0] - new_x.shape[0]]
    return (torch.cat([pool_x[keep], new_x]), torch.cat([pool_target[keep], new_target])), new_x.shape[0]


def cycle_loss(
    cycle: TorchCycle,
    x: torch.Tensor,
    target: torch.Tensor,
    action: torch.Tensor,
    hp: GradientSettings,
    substeps: int,
) -> torch.Tensor:
    """The differentiable objective of one cycle: the log-distance at its end plus the torque and box penalties."""
    end, torques, _ = cycle.run(x, target, action, substeps)
    torque_excess = torch.relu(torques.abs() / cycle.torque_limit - hp.torque_margin)
    action_excess = torch.relu(action.abs() - 1.0)
    return (
        torch.log(cycle.distance(end, target) + hp.floor).mean()
        + hp.torque_weight * (torque_excess**2).mean(dim=1).mean()
        + hp.action_weight * (action_excess**2).sum(dim=1).mean()
    )


def gradient_step(
    loss: torch.Tensor, optimizer: torch.optim.Optimizer, parameters: list[torch.nn.Parameter], grad_clip: float
) -> float:
    """One clipped Adam step on ``loss``, skipped where the loss is not finite; returns the loss."""
    optimizer.zero_grad()
    if torch.isfinite(loss):
        loss.backward()
        torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
        optimizer.step()
    return float(loss.detach())


def save_checkpoint(
    path: Path,
    model: PPO,
    optimizer: torch.optim.Optimizer,
    pool: tuple[torch.Tensor, torch.Tensor],
    state: dict[str, Any],
    generator: torch.Generator,
) -> None:
    """Everything a gradient stage needs to resume where it stopped."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"policy": model.policy.state_dict(), "optimizer": optimizer.state_dict(), "pool_x": pool[0],
                "pool_target": pool[1], "state": state, "generator": generator.get_state()}, path)  # fmt: skip


def load_checkpoint(
    path: Path, model: PPO, optimizer: torch.optim.Optimizer, generator: torch.Generator
) -> tuple[tuple[torch.Tensor, torch.Tensor], dict[str, Any]]:
    """Restore what ``save_checkpoint`` saved into ``model``, ``optimizer`` and ``generator``; returns the pool and state."""
    saved = torch.load(path, weights_only=False)
    model.policy.load_state_dict(saved["policy"])
    optimizer.load_state_dict(saved["optimizer"])
    generator.set_state(saved["generator"])
    return (saved["pool_x"], saved["pool_target"]), saved["state"]


def log_row(row: dict[str, Any]) -> None:
    print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)


def write_curve(path: Path, rows: list[dict[str, Any]]) -> None:
    """The learning curve as CSV; its columns are the last row's, then any that only earlier rows have."""
    fields = list(dict.fromkeys([key for row in [rows[-1], *rows] for key in row]))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _hyperparameter_record(hp: Hyperparameters) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(hp).items()}


def train(seed: int, output: Path, hp: Hyperparameters, command: str) -> dict[str, Any]:
    """Train one seed into ``output``; resume from its checkpoint, or return at once if it is already trained."""
    if not 0 <= seed < MAX_SEEDS:
        raise ValueError(
            f"seed must lie in [0, {MAX_SEEDS}) so that task seeds stay below {EVALUATION_SEED}, got {seed}"
        )
    finished = output / "config.yml"
    if finished.is_file() and (output / "model.zip").is_file():
        done = yaml.safe_load(finished.read_text())
        if done.get("hyperparams") == _hyperparameter_record(hp):
            print(f"seed {seed}: already trained in {output}", flush=True)
            return done
    torch.manual_seed(seed)
    model, env = make_policy(seed, hp)
    cycle = TorchCycle(env)
    parameters = list(model.policy.pi_features_extractor.parameters()) + list(
        model.policy.mlp_extractor.policy_net.parameters()
    ) + list(model.policy.action_net.parameters())  # fmt: skip
    optimizer = torch.optim.Adam(parameters, lr=hp.learning_rate)
    suite = random_suite(hp.dev_tasks, DEV_SUITE_SEED)
    dev = (
        torch.tensor([t.initial_state for t in suite], dtype=torch.float64),
        torch.tensor([t.target for t in suite], dtype=torch.float64),
    )
    checkpoint_path = output / "checkpoint.pt"
    state: dict[str, Any] = {"iteration": 0, "curve": [], "wall": 0.0, "cpu": 0.0, "cycles": 0, "refresh": 0}
    pool = tasks_tensor(hp.pool, TASK_SEED_BASE + 100 * seed, hp.min_error_scale)
    generator = torch.Generator().manual_seed(seed)
    if checkpoint_path.is_file():
        pool, state = load_checkpoint(checkpoint_path, model, optimizer, generator)
        print(f"resumed at iteration {state['iteration']}", flush=True)
    wall0, cpu0 = time.perf_counter() - state["wall"], time.process_time() - state["cpu"]
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    if hp.label_tasks > 0 and hp.formulation == "loop":
        labels = loop_labels(cycle, hp.label_tasks, seed, hp.min_error_scale, output / "labels.npz")
    elif hp.label_tasks > 0:
        labels = expert_labels(hp.label_tasks, seed, hp.min_error_scale, output / "labels.npz")
    else:
        labels = {k: torch.zeros(0, n, dtype=torch.float64) for k, n in (("x", 4), ("target", 2), ("labels", 8))}
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if "label_cpu" not in state:  # the labelling processes' CPU time, counted once
        state["label_cpu"] = (after.ru_utime + after.ru_stime) - (children.ru_utime + children.ru_stime)
    label_x, label_target = labels["x"], labels["target"]
    label_v = labels["actions"] if "actions" in labels else label_actions(cycle, labels)
    state["labels"] = int(label_x.shape[0])
    if state["labels"] == 0 and (hp.bc_iterations > 0 or hp.anchor_weight > 0):
        raise ValueError("bc_iterations and anchor_weight need label_tasks > 0")

    def clock() -> tuple[float, float]:
        return time.perf_counter() - wall0, time.process_time() - cpu0 + state["label_cpu"]

    def record(loss: float) -> None:
        wall, cpu = clock()
        row = {"iteration": state["iteration"], "env_steps": state["cycles"] * cycle.n, "train_loss": loss,
               **dev_metrics(model, cycle, dev), "wall_time_s": round(wall, 1), "cpu_time_s": round(cpu, 1)}  # fmt: skip
        state["curve"].append(row)
        log_row(row)

    total = hp.bc_iterations + hp.iterations
    losses: list[float] = []
    while state["iteration"] < total:
        it = state["iteration"]
        apg = it - hp.bc_iterations  # < 0 during behaviour cloning
        if apg > 0 and apg % hp.refresh_every == 0:
            state["refresh"] += 1
            task_seed = TASK_SEED_BASE + 100 * seed + state["refresh"] % 100
            pool, simulated = refresh_pool(model, cycle, pool, task_seed, hp, hp.train_substeps, generator)
            state["cycles"] += simulated
        phase_length = hp.bc_iterations if apg < 0 else hp.iterations
        fraction = (it if apg < 0 else apg) / max(1, phase_length - 1)
        lr = hp.learning_rate * (hp.final_learning_rate / hp.learning_rate) ** fraction
        for group in optimizer.param_groups:
            group["lr"] = lr
        imitation = torch.zeros((), dtype=torch.float64)
        if state["labels"]:
            labelled = torch.randint(0, label_x.shape[0], (hp.batch,), generator=generator)
            predicted = deterministic_action(model, cycle.observation(label_x[labelled], label_target[labelled]))
            imitation = ((predicted - label_v[labelled]) ** 2).sum(dim=1).mean()
        if apg < 0:
            loss = imitation
        else:
            index = torch.randint(0, pool[0].shape[0], (hp.batch,), generator=generator)
            x, target = pool[0][index], pool[1][index]
            action = deterministic_action(model, cycle.observation(x, target))
            anchor = hp.anchor_weight * max(0.0, 1.0 - apg / max(1, hp.anchor_iterations))
            loss = cycle_loss(cycle, x, target, action, hp, hp.train_substeps) + anchor * imitation
            state["cycles"] += hp.batch
        losses.append(gradient_step(loss, optimizer, parameters, hp.grad_clip))
        state["iteration"] = it + 1
        if state["iteration"] % hp.evaluate_every == 0 or state["iteration"] == total:
            record(float(np.mean(losses[-hp.evaluate_every :])))
        if state["iteration"] % hp.checkpoint_every == 0:
            state["wall"], state["cpu"] = clock()
            save_checkpoint(checkpoint_path, model, optimizer, pool, state, generator)
    wall, cpu = clock()
    output.mkdir(parents=True, exist_ok=True)
    model.save(output / "model.zip")
    write_curve(output / "evaluations.csv", state["curve"])
    config = {
        "algo": "ppo",
        "level": "cycle",
        "env_id": "Underactuated2RCycle-v0",
        "env_kwargs": env_kwargs_for(hp),
        "seed": seed,
        "method": (
            "behaviour cloning on branch-consistent loop labels (continuation), then analytic policy gradient"
            " through a differentiable rollout of the cycle on on-policy states, anchored to the labels at first"
            if hp.bc_iterations and hp.formulation == "loop"
            else "behaviour cloning on expert labels, then analytic policy gradient through a differentiable"
            " rollout of the cycle on on-policy states, anchored to the labels at first"
            if hp.bc_iterations
            else "analytic policy gradient through a differentiable rollout of the cycle, on-policy states"
        ),
        "hyperparams": _hyperparameter_record(hp),
        "budget": {
            "iterations": state["iteration"],
            "expert_labels": state["labels"],
            "label_tasks": hp.label_tasks,
            "simulated_cycles": state["cycles"],
            "env_steps": state["cycles"] * cycle.n,
            "wall_time_s": round(wall, 1),
            "cpu_time_s": round(cpu, 1),
        },
        "final_dev": state["curve"][-1],
        "command": command,
        "git_commit": git_commit(),
    }
    (output / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    checkpoint_path.unlink(missing_ok=True)
    (output / "labels.npz").unlink(missing_ok=True)
    return config


def _train_one(seed: int, output: Path, hp: Hyperparameters, command: str, threads: int) -> dict[str, Any]:
    torch.set_num_threads(threads)
    return train(seed, output, hp, command)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help=f"training seeds, 0 to {MAX_SEEDS - 1}")
    parser.add_argument("--jobs", type=int, default=1, help="seeds trained at once, one process each")
    parser.add_argument(
        "--quick", action="store_true", help="smoke sizes into --output-root (default a scratch folder)"
    )
    parser.add_argument("--output-root", type=Path, default=None, help="folder of the seed<k>/ folders")
    parser.add_argument("--iterations", type=int, default=None)
    parser.add_argument("--bc", action="store_true", help="behaviour cloning on expert labels first, then anchored APG")
    parser.add_argument("--loop", action="store_true", help="the loop formulation: labels by continuation from loops")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per seed")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    hp = Hyperparameters.quick() if args.quick else Hyperparameters()
    if args.bc:
        hp = (
            replace(hp, **WITH_EXPERT_LABELS)
            if not args.quick
            else replace(hp, label_tasks=8, bc_iterations=5, anchor_weight=1.0)
        )
    if args.loop:
        hp = (
            replace(hp, **LOOP_VARIANT)
            if not args.quick
            else replace(hp, formulation="loop", label_tasks=8, bc_iterations=5, anchor_weight=1.0)
        )
    if args.iterations is not None:
        hp.iterations = args.iterations
    default_root = MODELS / ("loop_cycle" if args.loop else "apg_cycle")
    root = args.output_root or (Path("/tmp/apg_quick") if args.quick else default_root)
    command = ("python baselines/cycle_gradient.py " + " ".join(sys.argv[1:] if argv is None else argv)).strip()
    jobs = [(seed, root / f"seed{seed}", hp, command, args.threads) for seed in args.seeds]
    if args.jobs == 1:
        configs = [_train_one(*job) for job in jobs]
    else:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        with ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn")) as pool:
            configs = list(pool.map(_train_one, *zip(*jobs, strict=True)))
    for seed, config in zip(args.seeds, configs, strict=True):
        print(f"seed {seed}:", yaml.safe_dump(config["final_dev"]), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
