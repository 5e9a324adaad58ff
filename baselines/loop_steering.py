"""Learned loop steering: a cycle-level SB3 policy shaped as a loop plus a gain, fitted locally, then cloned with DAgger.

    python baselines/loop_steering.py --seeds 0 1 2 3 4     # baselines/models/loop_cycle/seed<k>
    python baselines/loop_steering.py --labels-only --workers 2   # only the shared label sets, 2 processes
    python baselines/loop_steering.py --quick               # smoke sizes, into a scratch folder
    python baselines/loop_steering.py --seeds 2 --dagger-rounds 4   # one round more than the default on a finished seed

The env is ``Underactuated2RCycle-v0`` with ``LOOP_ENV_KWARGS`` (``joint1_to_target=True``,
three joint-1 landing corrections, a 1.25 s period). The policy is
``underactuated2r.evaluation.loop_policy.LoopSteeringPolicy``: ``v = L(theta2) + G(theta2)
@ eps + R(eps, theta2)``.

1. **Loops and gains.** At Chebyshev points of each piece of ``|theta2|``, the loop of the
   family of ``baselines/loop_labels.py`` (polished at that angle) and the least-norm
   first-order change of the loop that cancels a start error ``eps``: ``G = -pinv(J_v)
   J_eps``, with ``J_v`` and ``J_eps`` the forward-difference Jacobians of the passive
   joint's end state.
2. **Local fit.** ``L`` and ``G`` are fitted by least squares on their Chebyshev basis and
   checked on loops at other angles. ``R`` is still zero: the local part alone, iterated
   cycle after cycle, converges quadratically from small errors (``local_check``).
3. **Cloning the rest.** ``R`` is regressed on what the continuation labels of
   ``baselines/loop_labels.py`` need beyond ``L + G eps``, relative to the error's size.
4. **DAgger.** Each round runs the policy on fresh training tasks, labels the cycle starts
   it visits by continuation (the teacher runs at training time only), and clones ``R``
   again on all the labels so far.
5. **Through the cycle** (``--iterations N``, off by default): the analytic policy gradient
   of ``baselines/cycle_gradient.py`` (the same log-distance loss, torque and box penalties,
   on-policy states) on ``R``, with ``L`` and ``G`` ten times slower. From the DAgger policy
   it has so far lowered the development success.

The label sets are drawn once (``label_data_seed``) and shared by all training seeds, which
differ in the network's initialisation, the held-out split, the minibatches and their DAgger
tasks; they are cached in ``baselines/models/loop_cycle/labels/`` (not committed) with the CPU
time they took, which ``config.yml`` reports beside the seed's own. Training tasks use
generator seeds below 10 000; the learning curve uses
``random_suite(200, seed=1000)``. Each seed checkpoints the gradient stage and caches its DAgger
rounds' labels until it finishes. The folder holds ``model.zip``, ``config.yml`` (``level: cycle``,
with the fit, the cloning and each DAgger round's development success) and ``evaluations.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import multiprocessing
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cycle_gradient as cg
import loop_labels as ll
import numpy as np
import torch
import yaml
from stable_baselines3 import PPO

from underactuated2r.envs.cycle import Underactuated2RCycleEnv
from underactuated2r.evaluation.loop_policy import PIECES, LoopSteeringPolicy, error_vector, piece_basis
from underactuated2r.tasks import random_suite

ROOT = Path(__file__).resolve().parents[1]
#: Seeds of the DAgger rounds' task generators: ``DAGGER_SEED_BASE + 100 * seed + round``, in [9000, 10000).
DAGGER_SEED_BASE = 9000
MODELS = ROOT / "baselines" / "models"


@dataclass
class Hyperparameters:
    #: Chebyshev degree of ``L`` and ``G`` on each piece, and the fitted loops per piece.
    degree: int = 32
    local_per_piece: int = 400
    residual_arch: tuple[int, ...] = (512, 512, 512)
    #: Label task sets ``(tasks, smallest error scale)``: each task's errors shrink by a log-uniform factor down
    #: to that scale (1: the task distribution itself).
    label_sets: tuple[tuple[int, float], ...] = ((8000, 1.0), (4000, 0.03))
    #: The label tasks of every training seed are drawn with this data seed (one shared, cached data set, as
    #: offline benchmarks share theirs); ``None``: each training seed draws its own.
    label_data_seed: int | None = 0
    #: Continuation steps from the loop to each label (the last one solves to ``loop_labels.TOLERANCE``).
    label_steps: int = ll.STEPS
    #: Where the continuation to the target fails, the passive-joint subgoals tried in turn (fractions of the way).
    label_subgoals: tuple[float, ...] = ()
    #: ``(reach, floor)`` of ``loop_labels.scheduled_fraction``: every label aims at a passive-joint subgoal part of
    #: the way, continuously in the state (empty: labels aim at the target).
    label_schedule: tuple[float, ...] = ()
    #: The share of the labels held out to measure the cloning.
    held_out: float = 0.1
    bc_iterations: int = 30000
    bc_learning_rate: float = 1e-3
    bc_batch: int = 1024
    #: DAgger: rounds of labels at the policy's own cycle starts, tasks run and labels drawn per round.
    #: Three, chosen on the development suite; ``config.yml`` lists its success after each round.
    dagger_rounds: int = 3
    dagger_tasks: int = 1000
    dagger_labels: int = 2000
    #: Adam steps of each DAgger round's cloning, from the weights so far (the first cloning takes ``bc_iterations``).
    dagger_iterations: int = 6000
    #: Errors below this size weigh as this size in the cloning loss, which is relative to the error.
    bc_error_floor: float = 0.1
    iterations: int = 0
    learning_rate: float = 3e-4
    final_learning_rate: float = 2e-5
    #: ``L`` and ``G`` go on learning through the cycle, this much slower than ``R``.
    local_learning_rate_ratio: float = 0.1
    batch: int = 256
    pool: int = 30000
    refresh_every: int = 100
    refresh_tasks: int = 512
    min_error_scale: float = 0.01
    floor: float = 1e-4
    torque_margin: float = 0.9
    torque_weight: float = 10.0
    action_weight: float = 10.0
    grad_clip: float = 1.0
    dev_tasks: int = 200
    #: Integrator substeps of the development and local checks' exact episodes (they only measure).
    check_substeps: int = 8
    evaluate_every: int = 250
    checkpoint_every: int = 250

    @classmethod
    def quick(cls) -> Hyperparameters:
        return cls(degree=4, local_per_piece=8, label_sets=((8, 1.0), (8, 0.03)), residual_arch=(16, 16), dagger_rounds=1, dagger_tasks=4, dagger_labels=8, dagger_iterations=3, bc_iterations=5, iterations=4, pool=200, label_steps=2, check_substeps=1,
                   refresh_every=2, refresh_tasks=8, dev_tasks=4, evaluate_every=2, checkpoint_every=2)  # fmt: skip


def recorded(hp: Hyperparameters) -> dict[str, Any]:
    """``hp`` as ``config.yml`` records it (tuples become lists), so a finished run's record compares equal."""
    return yaml.safe_load(yaml.safe_dump(asdict(hp)))


def with_defaults(before: dict[str, Any]) -> dict[str, Any]:
    """A recorded ``hyperparams`` with the fields it predates at their defaults (which kept the old behaviour)."""
    return {**recorded(Hyperparameters()), **before}


def family_for(cycle: cg.TorchCycle, root: Path) -> ll.LoopFamily:
    """The loop family, cached in ``root/loop_family.pt`` (the same for every seed)."""
    path = root / "loop_family.pt"
    if path.is_file():
        saved = torch.load(path)
        return ll.LoopFamily(saved["grid"], saved["loops"])
    family = ll.loop_family(cycle, verbose=True)
    root.mkdir(parents=True, exist_ok=True)
    torch.save({"grid": family.grid, "loops": family.loops}, path)
    return family


def piece_angles(n: int) -> torch.Tensor:
    """``n`` Chebyshev points of each of ``PIECES`` (``3 n`` angles of ``theta2 > 0``): where a polynomial fit is best conditioned."""
    nodes = torch.cos(math.pi * (torch.arange(n, dtype=torch.float64) + 0.5) / n)
    return torch.cat([0.5 * (low + high) + 0.5 * (high - low) * nodes for low, high in PIECES])


@torch.no_grad()
def local_data(cycle: cg.TorchCycle, family: ll.LoopFamily, theta2: torch.Tensor) -> dict[str, torch.Tensor]:
    """Loops and their gains at the angles ``theta2`` (valid ones only)."""
    loop, residual = family.at(cycle, theta2, iterations=10)
    jacobian_v, gain = ll.first_order_gain(cycle, loop, theta2)
    singular = torch.linalg.svdvals(jacobian_v)[:, -1]
    valid = (residual < 1e-7) & (loop.abs() <= 1.0).all(dim=1) & (singular > 1e-2)
    return {"theta2": theta2[valid], "loop": loop[valid], "gain": gain[valid], "valid": valid}


def make_model(seed: int, hp: Hyperparameters | None = None) -> tuple[PPO, Underactuated2RCycleEnv]:
    hp = hp or Hyperparameters()
    env = Underactuated2RCycleEnv(**cg.LOOP_ENV_KWARGS)
    actor = {"speed_scale": env.plant.speed_scale, "speed_weight": env.end_speed_weight, "degree": hp.degree,
             "residual_arch": list(hp.residual_arch)}  # fmt: skip
    kwargs = {"actor_kwargs": actor, "log_std_init": -4.0}
    return PPO(LoopSteeringPolicy, env, policy_kwargs=kwargs, seed=seed, device="cpu"), env


@torch.no_grad()
def fit_local(model: PPO, data: dict[str, torch.Tensor], check: dict[str, torch.Tensor]) -> dict[str, float]:
    """Least squares for ``L`` and ``G`` on the loops and gains; errors on the held-out ``check`` loops.

    The fit is in float64 (the layers then hold it in float32). The errors are action
    norms for the loops, and relative to each gain entry's spread for the gains.
    """
    actor = model.policy.mlp_extractor
    basis = piece_basis(data["theta2"], actor.degree)
    n = len(data["theta2"])
    ridge = 1e-10 * torch.eye(basis.shape[1], dtype=basis.dtype)
    normal = basis.T @ basis + ridge
    loop_weights = torch.linalg.solve(normal, basis.T @ data["loop"])
    gain_weights = torch.linalg.solve(normal, basis.T @ data["gain"].reshape(n, -1))
    actor.loop.weight.copy_(loop_weights.T.float())
    actor.gain.weight.copy_(gain_weights.T.float())
    loop, gain = actor.loop_and_gain(check["theta2"].float())
    loop_error = (loop.double() - check["loop"]).norm(dim=1)
    spread = data["gain"].reshape(n, -1).std(dim=0).clamp(min=1e-3)
    gain_error = ((gain.double() - check["gain"]).reshape(len(loop), -1) / spread).pow(2).mean().sqrt()
    return {
        "loop_error_median": float(loop_error.median()),
        "loop_error_p99": float(loop_error.quantile(0.99)),
        "loop_error_max": float(loop_error.max()),
        "gain_relative_rms": float(gain_error),
        "local_points": n,
        "check_points": len(loop),
    }


def clone_residual(model: PPO, cycle: cg.TorchCycle, labels: dict[str, torch.Tensor], hp: Hyperparameters,
                   seed: int, iterations: int | None = None) -> dict[str, float]:  # fmt: skip
    """Regress ``R`` on what the continuation labels need beyond the local part, relative to the error size.

    The loss is ``|R - (label - L - G eps)|^2 / max(|eps|, bc_error_floor)^2``: a cycle need only
    shrink the error by a fraction, so a large error tolerates a proportionally larger action error.
    Returns the median relative error after cloning.
    """
    actor = model.policy.mlp_extractor
    observation = cycle.observation(labels["x"], labels["target"])
    with torch.no_grad():
        features, sign = actor.residual_features(observation)
        gate = actor.residual_gate(observation)
        wanted = sign * (labels["actions"].float() - actor.local(observation))
        size = error_vector(observation, actor.speed_scale, actor.speed_weight).norm(dim=1)
        weight = 1.0 / size.clamp(min=hp.bc_error_floor) ** 2
    optimizer = torch.optim.Adam(actor.residual.parameters(), lr=hp.bc_learning_rate)
    generator = torch.Generator().manual_seed(seed)
    iterations = hp.bc_iterations if iterations is None else iterations
    for it in range(iterations):
        fraction = it / max(1, iterations - 1)
        for group in optimizer.param_groups:
            group["lr"] = hp.bc_learning_rate * (1e-2) ** fraction
        index = torch.randint(0, len(wanted), (hp.bc_batch,), generator=generator)
        miss = gate[index] * actor.residual(features[index]) - wanted[index]
        loss = ((miss**2).sum(dim=1) * weight[index]).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return {"labels": len(wanted), "relative_error_median": relative_error(model, cycle, labels, hp)}


def _number(text: str) -> int | float:
    """A number of an ``evaluations.csv`` cell: an int where it is one, else a float (``nan`` included)."""
    try:
        return int(text)
    except ValueError:
        return float(text)


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the labelling workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _labelled(path: Path, make: Any) -> dict[str, torch.Tensor]:
    """Labels ``{x, target, actions}`` from ``path``, made by ``make()`` and saved there first (valid ones only).

    The file also records the CPU seconds that making it took (``cpu_time_s``, returned as a float).
    """
    if not path.is_file():
        start = _cpu_seconds()
        x, target, actions, valid = make()
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, x=x.numpy(), target=target.numpy(), actions=actions.numpy(), valid=valid.numpy(),
                            cpu_time_s=np.float64(_cpu_seconds() - start))  # fmt: skip
    with np.load(path) as data:
        keep = data["valid"]
        labels: dict[str, Any] = {
            k: torch.tensor(data[k][keep], dtype=torch.float64) for k in ("x", "target", "actions")
        }
        labels["cpu_time_s"] = float(data["cpu_time_s"]) if "cpu_time_s" in data else math.nan
        return labels


_WORKER: dict[str, Any] = {}


def _label_chunk(bounds: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Continuation labels of one chunk of the states in ``_WORKER`` (a forked worker's share)."""
    low, high = bounds
    w = _WORKER
    return ll.continuation_labels(
        w["cycle"],
        w["family"],
        w["x"][low:high],
        w["target"][low:high],
        w["steps"],
        w["subgoals"],
        w["direct"],
        w["schedule"],
    )


def continuation(cycle: cg.TorchCycle, family: ll.LoopFamily, x: torch.Tensor, target: torch.Tensor,
                 workers: int = 1, chunk: int = 1000, steps: int = ll.STEPS,
                 subgoals: tuple[float, ...] = (), direct: bool = True,
                 schedule: tuple[float, ...] = ()) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """``ll.continuation_labels`` in chunks of ``chunk`` states over ``workers`` forked processes (the same labels).

    ``schedule``: ``(reach, floor)`` of ``ll.scheduled_fraction``, or empty for labels aimed at the target.
    """
    chunks = [(i, min(len(x), i + chunk)) for i in range(0, len(x), chunk)]
    _WORKER.update(cycle=cycle, family=family, x=x, target=target, steps=steps, subgoals=tuple(subgoals), direct=direct,
                   schedule=tuple(schedule) if schedule else None)  # fmt: skip
    try:
        if workers > 1 and len(chunks) > 1:
            context = multiprocessing.get_context("fork")
            with context.Pool(min(workers, len(chunks)), initializer=torch.set_num_threads, initargs=(1,)) as pool:
                parts = pool.map(_label_chunk, chunks, chunksize=1)
        else:
            parts = [_label_chunk(bounds) for bounds in chunks]
    finally:
        _WORKER.clear()
    return torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts])


def label_set(cycle: cg.TorchCycle, family: ll.LoopFamily, n: int, scale: float, data_seed: int, index: int,
              path: Path, workers: int = 1, steps: int = ll.STEPS, subgoals: tuple[float, ...] = (),
              direct_path: Path | None = None, schedule: tuple[float, ...] = ()) -> dict[str, torch.Tensor]:  # fmt: skip
    """Continuation labels at ``n`` rest tasks (errors shrunk down to ``scale``), cached in ``path``.

    Generator seed ``LABEL_SEED_BASE + 150 + 100 data_seed + 20 index``, in [6150, 9100): apart from
    the other generators. With ``subgoals``, the set without them (cached in ``direct_path``) is
    made or read first, and only its states without a label are continued towards the subgoals:
    those are the only labels that the subgoals change. With ``schedule`` every label aims at
    its scheduled subgoal (``ll.scheduled_fraction``); the subgoals then fill that set.
    """

    def make() -> tuple[torch.Tensor, ...]:
        x, target = cg.tasks_tensor(n, cg.LABEL_SEED_BASE + 150 + 100 * data_seed + 20 * index, scale)
        return x, target, *continuation(cycle, family, x, target, workers, steps=steps, schedule=schedule)

    if not subgoals:
        return _labelled(path, make)
    if direct_path is None:
        raise ValueError("label_set with subgoals needs direct_path, the cache of the set without them")

    direct = _labelled(direct_path, make)

    def fill() -> tuple[torch.Tensor, ...]:
        with np.load(direct_path) as data:
            x, target, actions, valid = (torch.tensor(data[k]) for k in ("x", "target", "actions", "valid"))
        missing = torch.nonzero(~valid).flatten()
        found, ok = continuation(cycle, family, x[missing], target[missing], workers, steps=steps,
                                 subgoals=subgoals, direct=False)  # fmt: skip
        actions[missing[ok]], valid[missing[ok]] = found[ok], True
        return x, target, actions, valid

    labels = _labelled(path, fill)
    labels["cpu_time_s"] += direct["cpu_time_s"]  # the subgoal file records the filling only
    return labels


def label_path(root: Path, output: Path, hp: Hyperparameters, index: int, subgoals: bool = True) -> Path:
    """Where label set ``index`` is cached: shared under ``root/labels`` or in the seed's own folder.

    ``subgoals=False``: where the set without ``hp.label_subgoals`` is (the one they fill in).
    """
    suffix = "_schedule" + "-".join(f"{f:g}" for f in hp.label_schedule) if hp.label_schedule else ""
    if subgoals and hp.label_subgoals:
        suffix += "_subgoals" + "-".join(f"{f:g}" for f in hp.label_subgoals)
    if hp.label_data_seed is None:
        return output / f"labels{index}{suffix}.npz"
    n, scale = hp.label_sets[index]
    steps = "" if hp.label_steps == ll.STEPS else f"_steps{hp.label_steps}"
    return root / "labels" / f"data{hp.label_data_seed}_set{index}_{n}x{scale:g}{steps}{suffix}.npz"


def hp_label_set(cycle: cg.TorchCycle, family: ll.LoopFamily, hp: Hyperparameters, data_seed: int, index: int,
                 root: Path, output: Path, workers: int = 1) -> dict[str, torch.Tensor]:  # fmt: skip
    """Label set ``index`` of ``hp`` (``label_set`` with its sizes, steps, subgoals, schedule and cache paths)."""
    n, scale = hp.label_sets[index]
    return label_set(cycle, family, n, scale, data_seed, index, label_path(root, output, hp, index), workers,
                     hp.label_steps, hp.label_subgoals, label_path(root, output, hp, index, subgoals=False),
                     hp.label_schedule)  # fmt: skip


@torch.no_grad()
def relative_error(model: PPO, cycle: cg.TorchCycle, labels: dict[str, torch.Tensor], hp: Hyperparameters) -> float:
    """The cloning loss's relative error, median over ``labels``: ``|gate R - wanted| / max(|eps|, bc_error_floor)``."""
    actor = model.policy.mlp_extractor
    observation = cycle.observation(labels["x"], labels["target"])
    features, sign = actor.residual_features(observation)
    wanted = sign * (labels["actions"].float() - actor.local(observation))
    size = error_vector(observation, actor.speed_scale, actor.speed_weight).norm(dim=1)
    miss = (actor.residual_gate(observation) * actor.residual(features) - wanted).norm(dim=1)
    return float((miss / size.clamp(min=hp.bc_error_floor)).median())


def dagger_round(model: PPO, cycle: cg.TorchCycle, family: ll.LoopFamily, hp: Hyperparameters, seed: int,
                 round_index: int, path: Path, workers: int = 1) -> dict[str, torch.Tensor]:  # fmt: skip
    """Continuation labels at the cycle starts the policy visits on fresh training tasks (DAgger's teacher step).

    Starts inside the hold radius need no label; of the rest ``dagger_labels`` are drawn at random.
    """

    def make() -> tuple[torch.Tensor, ...]:
        x0, t0 = cg.tasks_tensor(hp.dagger_tasks, DAGGER_SEED_BASE + 100 * seed + round_index, hp.min_error_scale)
        starts = cg.episode(model, cycle, x0, t0, substeps=1)["starts"]
        x = starts.reshape(-1, 4)
        target = t0[:, None].expand(-1, starts.shape[1], -1).reshape(-1, 2)
        actor = model.policy.mlp_extractor
        size = error_vector(cycle.observation(x, target), actor.speed_scale, actor.speed_weight).norm(dim=1)
        keep = torch.nonzero(torch.isfinite(size) & (size >= actor.hold_radius)).flatten()
        generator = torch.Generator().manual_seed(DAGGER_SEED_BASE + 100 * seed + round_index)
        keep = keep[torch.randperm(len(keep), generator=generator)[: hp.dagger_labels]]
        return x[keep], target[keep], *continuation(cycle, family, x[keep], target[keep], workers,
                                                    steps=hp.label_steps, subgoals=hp.label_subgoals,
                                                    schedule=hp.label_schedule)  # fmt: skip

    return _labelled(path, make)


def local_check(model: PPO, cycle: cg.TorchCycle, n: int = 200, substeps: int = 8) -> dict[str, float]:
    """Success at 0.01 rad of 10 s episodes from rest tasks with errors shrunk to 1 %, 3 % and 10 %."""
    out = {}
    for scale in (0.01, 0.03, 0.1):
        x, target = cg.tasks_tensor(n, 7777)
        x[:, :2] = target - scale * cg.wrap(target - x[:, :2])
        final = cg.episode(model, cycle, x, target, substeps)["final"]
        out[f"local_success_{scale:g}"] = float(cycle.success(final, target, 0.01, 0.05).double().mean())
    return out


def training_labels(cycle: cg.TorchCycle, family: ll.LoopFamily, hp: Hyperparameters, seed: int, output: Path,
                    workers: int = 1) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor], float]:  # fmt: skip
    """The cloning labels of training seed ``seed``, the held-out share, and the label sets' CPU seconds.

    The split is drawn with the training seed, so a seed sees the same split every time it is trained.
    """
    data_seed = seed if hp.label_data_seed is None else hp.label_data_seed
    sets = [
        hp_label_set(cycle, family, hp, data_seed, k, output.parent, output, workers) for k in range(len(hp.label_sets))
    ]
    label_cpu = round(sum(part.pop("cpu_time_s") for part in sets), 1)
    labels = {key: torch.cat([part[key] for part in sets]) for key in sets[0]}
    order = torch.randperm(len(labels["x"]), generator=torch.Generator().manual_seed(seed))
    held = int(hp.held_out * len(order))
    held_out = {key: value[order[:held]] for key, value in labels.items()}
    return {key: value[order[held:]] for key, value in labels.items()}, held_out, label_cpu


def run_dagger(model: PPO, cycle: cg.TorchCycle, family: ll.LoopFamily, hp: Hyperparameters, seed: int,
               output: Path, labels: dict[str, torch.Tensor], dev: tuple[torch.Tensor, torch.Tensor],
               state: dict[str, Any], first: int, workers: int = 1) -> None:  # fmt: skip
    """DAgger rounds ``first`` .. ``hp.dagger_rounds - 1``, each aggregating its labels into ``labels``.

    ``labels`` must already hold the labels of the rounds before ``first`` (``dagger<k>.npz``, kept
    in the seed folder, so that a finished seed can take more rounds later and end where a run with
    that many rounds from the start would).
    """
    for k in range(first, hp.dagger_rounds):
        visited = dagger_round(model, cycle, family, hp, seed, k, output / f"dagger{k}.npz", workers)
        visited.pop("cpu_time_s")
        state["cycles"] += hp.dagger_tasks * cg.cycles_per_episode(cycle)  # the round's own episodes
        for key in labels:
            labels[key] = torch.cat([labels[key], visited[key]])
        cloned = clone_residual(model, cycle, labels, hp, seed + 1000 * (k + 1), hp.dagger_iterations)
        result = {"round": k + 1, "visited_labels": len(visited["x"]), **cloned}
        result.update(cg.dev_metrics(model, cycle, dev, hp.check_substeps))
        state["dagger"].append(result)
        print(f"seed {seed}: DAgger", result, flush=True)


def extendable_rounds(done: dict[str, Any] | None, hp: Hyperparameters, output: Path) -> int | None:
    """The DAgger rounds of the finished run ``done`` if ``hp`` only asks for more of them, else ``None``.

    Only without the policy-gradient phase (``iterations == 0``), which would come after the rounds,
    and only if every earlier round's labels are still in ``output``.
    """
    if done is None or hp.iterations != 0 or not hp.label_sets:
        return None
    before = dict(done.get("hyperparams", {}))
    rounds = before.get("dagger_rounds")
    if not isinstance(rounds, int) or rounds >= hp.dagger_rounds:
        return None
    if {**with_defaults(before), "dagger_rounds": hp.dagger_rounds} != recorded(hp):
        return None
    if not all((output / f"dagger{k}.npz").is_file() for k in range(rounds)):
        return None
    return rounds


def train(seed: int, output: Path, hp: Hyperparameters, command: str, workers: int = 1) -> dict[str, Any]:
    """Train (or resume, or give more DAgger rounds to) seed ``seed`` into ``output``; returns its ``config.yml``."""
    finished = output / "config.yml"
    done = None
    if finished.is_file() and (output / "model.zip").is_file():
        done = yaml.safe_load(finished.read_text())
        if with_defaults(done.get("hyperparams", {})) == recorded(hp):
            print(f"seed {seed}: already trained in {output}", flush=True)
            return done
    extend_from = extendable_rounds(done, hp, output)
    torch.manual_seed(seed)
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    model, env = make_model(seed, hp)
    cycle = cg.TorchCycle(env)
    checkpoint_path = output / "checkpoint.pt"
    suite = random_suite(hp.dev_tasks, cg.DEV_SUITE_SEED)
    dev = (torch.tensor([t.initial_state for t in suite], dtype=torch.float64),
           torch.tensor([t.target for t in suite], dtype=torch.float64))  # fmt: skip
    state: dict[str, Any] = {"iteration": 0, "curve": [], "cycles": 0, "refresh": 0, "wall": 0.0, "cpu": 0.0}
    actor = model.policy.mlp_extractor
    local_parameters = list(actor.loop.parameters()) + list(actor.gain.parameters())
    parameters = list(actor.residual.parameters()) + local_parameters
    optimizer = torch.optim.Adam([
        {"params": list(actor.residual.parameters()), "ratio": 1.0},
        {"params": local_parameters, "ratio": hp.local_learning_rate_ratio},
    ], lr=hp.learning_rate)  # fmt: skip
    generator = torch.Generator().manual_seed(seed)
    pool = cg.tasks_tensor(hp.pool, cg.TASK_SEED_BASE + 100 * seed, hp.min_error_scale)
    if checkpoint_path.is_file():
        pool, state = cg.load_checkpoint(checkpoint_path, model, optimizer, generator)
        wall0, cpu0 = time.perf_counter() - state["wall"], _cpu_seconds() - state["cpu"]
        print(f"seed {seed}: resumed at iteration {state['iteration']}", flush=True)
    elif extend_from is not None:
        assert done is not None
        model.set_parameters(str(output / "model.zip"), device="cpu")
        budget = done["budget"]
        wall0, cpu0 = time.perf_counter() - budget["wall_time_s"], _cpu_seconds() - budget["cpu_time_s"]
        state.update(fit=done["local_fit"], clone=done["residual_clone"], dagger=list(done["dagger"]),
                     cycles=budget["simulated_cycles"], label_cpu_time_s=budget["label_cpu_time_s"])  # fmt: skip
        family = family_for(cycle, output.parent)
        shared_start = _cpu_seconds()
        labels, _, _ = training_labels(cycle, family, hp, seed, output, workers)
        for k in range(extend_from):
            earlier = _labelled(output / f"dagger{k}.npz", None)
            earlier.pop("cpu_time_s")
            labels = {key: torch.cat([labels[key], earlier[key]]) for key in labels}
        cpu0 += _cpu_seconds() - shared_start  # loading the labels is not training
        with (output / "evaluations.csv").open(newline="") as handle:
            state["curve"] = [{key: _number(value) for key, value in row.items()} for row in csv.DictReader(handle)]
        print(f"seed {seed}: {extend_from} DAgger rounds done; {hp.dagger_rounds - extend_from} more", flush=True)
        run_dagger(model, cycle, family, hp, seed, output, labels, dev, state, extend_from, workers)
    else:
        for stale in output.glob("dagger*.npz"):  # made by a run with other hyperparameters
            stale.unlink()
        family = family_for(cycle, output.parent)
        data = local_data(cycle, family, piece_angles(hp.local_per_piece))
        check = local_data(cycle, family, piece_angles(max(4, hp.local_per_piece // 4) + 1))
        state["fit"] = fit_local(model, data, check)
        state["fit"].update(local_check(model, cycle, 50 if hp.local_per_piece < 100 else 200, hp.check_substeps))
        print(f"seed {seed}: local fit", state["fit"], flush=True)
        if hp.label_sets:
            shared_start = _cpu_seconds()
            labels, held_out, state["label_cpu_time_s"] = training_labels(cycle, family, hp, seed, output, workers)
            cpu0 += _cpu_seconds() - shared_start  # the shared sets' own time is reported apart
            state["clone"] = clone_residual(model, cycle, labels, hp, seed)
            if held_out["x"].shape[0]:
                state["clone"]["held_out_relative_error_median"] = relative_error(model, cycle, held_out, hp)
            state["clone"].update(cg.dev_metrics(model, cycle, dev, hp.check_substeps))
            print(f"seed {seed}: residual cloned", state["clone"], flush=True)
            state["dagger"] = []
            run_dagger(model, cycle, family, hp, seed, output, labels, dev, state, 0, workers)

    def clock() -> tuple[float, float]:
        return time.perf_counter() - wall0, _cpu_seconds() - cpu0

    def record(loss: float) -> None:
        wall, cpu = clock()
        row = {"iteration": state["iteration"], "env_steps": state["cycles"] * cycle.n, "train_loss": loss,
               **cg.dev_metrics(model, cycle, dev, hp.check_substeps), "wall_time_s": round(wall, 1), "cpu_time_s": round(cpu, 1)}  # fmt: skip
        state["curve"].append(row)
        cg.log_row(row)

    if not state["curve"] or extend_from is not None:
        record(math.nan)
    losses: list[float] = []
    while state["iteration"] < hp.iterations:
        it = state["iteration"]
        if it > 0 and it % hp.refresh_every == 0:
            state["refresh"] += 1
            task_seed = cg.TASK_SEED_BASE + 100 * seed + state["refresh"] % 100
            pool, simulated = cg.refresh_pool(model, cycle, pool, task_seed, hp, 1, generator)
            state["cycles"] += simulated
        lr = hp.learning_rate * (hp.final_learning_rate / hp.learning_rate) ** (it / max(1, hp.iterations - 1))
        for group in optimizer.param_groups:
            group["lr"] = lr * group["ratio"]
        index = torch.randint(0, pool[0].shape[0], (hp.batch,), generator=generator)
        x, target = pool[0][index], pool[1][index]
        action = cg.deterministic_action(model, cycle.observation(x, target))
        loss = cg.cycle_loss(cycle, x, target, action, hp, 1)
        state["cycles"] += hp.batch
        losses.append(cg.gradient_step(loss, optimizer, parameters, hp.grad_clip))
        state["iteration"] = it + 1
        if state["iteration"] % hp.evaluate_every == 0 or state["iteration"] == hp.iterations:
            record(float(np.mean(losses[-hp.evaluate_every :])))
        if state["iteration"] % hp.checkpoint_every == 0:
            state["wall"], state["cpu"] = clock()
            cg.save_checkpoint(checkpoint_path, model, optimizer, pool, state, generator)
    wall, cpu = clock()
    output.mkdir(parents=True, exist_ok=True)
    model.save(output / "model.zip")
    cg.write_curve(output / "evaluations.csv", state["curve"])
    config = {
        "algo": "ppo",
        "level": "cycle",
        "env_id": "Underactuated2RCycle-v0",
        "env_kwargs": dict(cg.LOOP_ENV_KWARGS),
        "seed": seed,
        "method": (
            "loop steering: loop and gain layers of the target angle fitted by least squares to loops found by"
            " continuation; a residual network cloned on continuation labels, then DAgger rounds at the policy's"
            " own cycle starts; analytic policy gradient through the cycle for `iterations` steps (0: none)"
        ),
        "hyperparams": recorded(hp),
        "local_fit": state.get("fit", {}),
        "residual_clone": state.get("clone", {}),
        "dagger": state.get("dagger", []),
        "budget": {
            "iterations": state["iteration"],
            "simulated_cycles": state["cycles"],
            "env_steps": state["cycles"] * cycle.n,
            "wall_time_s": round(wall, 1),
            "cpu_time_s": round(cpu, 1),
            "label_cpu_time_s": state.get("label_cpu_time_s"),
            "label_cpu_time_note": "the shared label sets' CPU time, spent once for all seeds, not in cpu_time_s",
        },
        "final_dev": state["curve"][-1],
        "command": command,
        "git_commit": cg.git_commit(),
    }
    (output / "config.yml").write_text(yaml.safe_dump(config, sort_keys=False))
    checkpoint_path.unlink(missing_ok=True)
    for path in output.glob("labels*.npz"):
        path.unlink(missing_ok=True)
    return config


def make_labels(root: Path, hp: Hyperparameters, seed: int, workers: int) -> None:
    """Make and cache the label sets that training seed ``seed`` uses."""
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.LOOP_ENV_KWARGS))
    family = family_for(cycle, root)
    data_seed = seed if hp.label_data_seed is None else hp.label_data_seed
    for k, (n, _) in enumerate(hp.label_sets):
        labels = hp_label_set(cycle, family, hp, data_seed, k, root, root / f"seed{seed}", workers)
        print(
            f"label set {k}: {len(labels['x'])} of {n} valid in {label_path(root, root / f'seed{seed}', hp, k)}",
            flush=True,
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument(
        "--quick", action="store_true", help="smoke sizes into --output-root (default a scratch folder)"
    )
    parser.add_argument("--output-root", type=Path, default=None)
    parser.add_argument("--iterations", type=int, default=None)
    parser.add_argument(
        "--dagger-rounds",
        type=int,
        default=None,
        help="DAgger rounds (a finished seed with fewer continues from its model)",
    )
    parser.add_argument(
        "--subgoals",
        type=float,
        nargs="+",
        default=None,
        help="passive-joint subgoals (fractions of the way, in (0, 1)) where a continuation label fails",
    )
    parser.add_argument(
        "--subgoal-schedule",
        type=float,
        nargs=2,
        default=None,
        metavar=("REACH", "FLOOR"),
        help="aim every label at a passive-joint subgoal: the whole way within REACH rad, towards FLOOR of it beyond",
    )
    parser.add_argument("--workers", type=int, default=1, help="processes that label (the labels do not depend on it)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the cloning (1: one core per run)")
    parser.add_argument("--labels-only", action="store_true", help="make and cache the shared label sets, then stop")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    hp = Hyperparameters.quick() if args.quick else Hyperparameters()
    if args.iterations is not None:
        hp.iterations = args.iterations
    if args.dagger_rounds is not None:
        if args.dagger_rounds < 0:
            parser.error(f"--dagger-rounds must be >= 0, got {args.dagger_rounds}")
        hp.dagger_rounds = args.dagger_rounds
    if args.subgoals is not None:
        bad = [f for f in args.subgoals if not 0.0 < f < 1.0]
        if bad:
            parser.error(f"--subgoals must lie in (0, 1), got {bad}")
        hp.label_subgoals = tuple(args.subgoals)
    if args.subgoal_schedule is not None:
        reach, floor = args.subgoal_schedule
        try:
            ll.check_schedule(reach, floor)
        except ValueError as error:
            parser.error(f"--subgoal-schedule: {error}")
        hp.label_schedule = (reach, floor)
    for seed in args.seeds:
        if not 0 <= seed < cg.MAX_SEEDS:
            parser.error(f"seeds must lie in [0, {cg.MAX_SEEDS}), got {seed}")
    root = args.output_root or (Path("/tmp/loop_quick") if args.quick else MODELS / "loop_cycle")
    command = ("python baselines/loop_steering.py " + " ".join(sys.argv[1:] if argv is None else argv)).strip()
    for seed in args.seeds:
        if args.labels_only:
            make_labels(root, hp, seed, args.workers)
            continue
        config = train(seed, root / f"seed{seed}", hp, command, args.workers)
        print(f"seed {seed}:", yaml.safe_dump(config["final_dev"]), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
