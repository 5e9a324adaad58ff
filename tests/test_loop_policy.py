"""The loop-steering policy: its structure, its symmetry and its round trip through SB3Agent.load."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import underactuated2r

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason='torch and SB3 are the "rl" extra'
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))


@pytest.fixture(scope="module")
def model():
    import loop_steering
    import torch

    torch.manual_seed(0)
    model, _env = loop_steering.make_model(0)
    with torch.no_grad():  # a residual that is not zero, so that every part of the actor is exercised
        for p in model.policy.mlp_extractor.residual.parameters():
            p.add_(0.01 * torch.randn_like(p))
    return model


def observation(state: list[float], target: list[float]) -> np.ndarray:
    import cycle_gradient

    env = gym.make(underactuated2r.CYCLE_ENV_ID, **cycle_gradient.LOOP_ENV_KWARGS)
    obs, _ = env.reset(seed=0, options={"initial_state": state, "target": target})
    env.close()
    return obs


def test_the_action_is_the_actor_output_and_the_loop_is_odd_in_theta2(model) -> None:
    import torch

    actor = model.policy.mlp_extractor
    obs = observation([0.2, 0.75, 0.1, -0.2], [0.3, 0.8])
    action, _ = model.predict(obs, deterministic=True)
    with torch.no_grad():
        expected = actor.forward_actor(torch.tensor(obs[None]))[0].numpy()
    np.testing.assert_allclose(action, np.clip(expected, -1, 1), atol=1e-6)
    # mirror: loop(-theta2) = -loop(theta2), gain(-theta2) = gain(theta2)
    theta2 = torch.tensor([0.8, -0.8, 2.0, -2.0])
    loop, gain = actor.loop_and_gain(theta2)
    np.testing.assert_allclose(loop[1].detach().numpy(), -loop[0].detach().numpy(), atol=1e-7)
    np.testing.assert_allclose(gain[3].detach().numpy(), gain[2].detach().numpy(), atol=1e-7)
    # the local part is linear in the error: doubling (errors, speeds) doubles the change from the loop
    at_target = actor.local(torch.tensor(observation([0.3, 0.8, 0.0, 0.0], [0.3, 0.8])[None]))
    small = actor.local(torch.tensor(observation([0.3, 0.79, 0.0, 0.0], [0.3, 0.8])[None]))
    double = actor.local(torch.tensor(observation([0.3, 0.78, 0.0, 0.0], [0.3, 0.8])[None]))
    np.testing.assert_allclose(
        (double - at_target).detach().numpy(), 2 * (small - at_target).detach().numpy(), rtol=1e-3
    )
    # beyond local_radius the error is shortened: a 0.5 rad error moves the action as much as a radius-long one
    far = actor.local(torch.tensor(observation([0.3, 0.3, 0.0, 0.0], [0.3, 0.8])[None]))
    edge = actor.local(torch.tensor(observation([0.3, 0.8 - actor.local_radius, 0.0, 0.0], [0.3, 0.8])[None]))
    np.testing.assert_allclose(far.detach().numpy(), edge.detach().numpy(), atol=1e-5)


def test_a_fresh_residual_is_zero_and_the_action_net_is_a_fixed_identity() -> None:
    import loop_steering
    import torch

    fresh, _ = loop_steering.make_model(1)
    actor = fresh.policy.mlp_extractor
    obs = torch.tensor(observation([0.0, 1.0, 0.0, 0.0], [0.2, 1.1])[None])
    np.testing.assert_allclose(actor.forward_actor(obs).detach().numpy(), actor.local(obs).detach().numpy(), atol=0)
    np.testing.assert_allclose(fresh.policy.action_net.weight.detach().numpy(), np.eye(6))
    assert not any(p.requires_grad for p in fresh.policy.action_net.parameters())


def test_sb3agent_loads_a_loop_steering_folder_and_runs_it_on_the_standard_env(model, tmp_path: Path) -> None:
    import cycle_gradient

    from underactuated2r.evaluation.agents import CycleAgent, SB3Agent

    model.save(tmp_path / "model.zip")
    config = {"algo": "ppo", "level": "cycle", "env_id": underactuated2r.CYCLE_ENV_ID,
              "env_kwargs": dict(cycle_gradient.LOOP_ENV_KWARGS)}  # fmt: skip
    (tmp_path / "config.yml").write_text(yaml.safe_dump(config))
    agent = SB3Agent.load(tmp_path)
    assert isinstance(agent, CycleAgent)
    obs = observation([0.2, 0.75, 0.0, 0.0], [0.3, 0.8])
    expected, _ = model.predict(obs, deterministic=True)
    loaded, _ = agent.model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(loaded, expected)
    env = gym.make(underactuated2r.ENV_ID)
    obs, _ = env.reset(seed=0, options={"initial_state": [0.2, 0.75, 0.0, 0.0], "target": [0.3, 0.8]})
    for _ in range(130):  # more than one 1.25 s cycle
        action, _ = agent.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    assert agent.diagnostics["cycles"] == 2


def test_a_quick_loop_steering_run_writes_a_folder_that_sb3agent_loads(tmp_path: Path) -> None:
    import shutil

    import loop_steering

    from underactuated2r.evaluation.agents import CycleAgent, SB3Agent

    shutil.copy(ROOT / "baselines" / "models" / "loop_cycle" / "loop_family.pt", tmp_path / "loop_family.pt")
    assert loop_steering.main(["--quick", "--output-root", str(tmp_path)]) == 0
    folder = tmp_path / "seed0"
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert config["level"] == "cycle" and config["env_kwargs"]["joint1_corrections"] == 3
    assert config["local_fit"]["local_points"] > 0 and config["residual_clone"]["labels"] > 0
    assert [r["round"] for r in config["dagger"]] == [1] and config["dagger"][0]["labels"] >= config["residual_clone"][
        "labels"
    ]
    assert config["budget"]["env_steps"] > 0 and not (folder / "checkpoint.pt").exists()
    agent = SB3Agent.load(folder)
    assert isinstance(agent, CycleAgent)
    assert isinstance(agent.model.policy.mlp_extractor, type(loop_steering.make_model(0)[0].policy.mlp_extractor))

    first_round = (folder / "model.zip").read_bytes()
    assert loop_steering.main(["--quick", "--output-root", str(tmp_path), "--dagger-rounds", "2"]) == 0
    extended = yaml.safe_load((folder / "config.yml").read_text())
    assert [r["round"] for r in extended["dagger"]] == [1, 2] and extended["hyperparams"]["dagger_rounds"] == 2
    assert (
        extended["dagger"][0] == config["dagger"][0] and extended["dagger"][1]["labels"] > config["dagger"][0]["labels"]
    )
    assert (folder / "model.zip").read_bytes() != first_round
    with pytest.raises(SystemExit):
        loop_steering.main(["--quick", "--output-root", str(tmp_path), "--dagger-rounds", "-1"])


def test_a_subgoal_schedule_has_its_own_label_cache_and_bad_schedules_are_refused(tmp_path) -> None:
    import loop_steering

    root, output = tmp_path, tmp_path / "seed0"
    direct = loop_steering.Hyperparameters()
    scheduled = loop_steering.Hyperparameters(label_schedule=(0.15, 0.5))
    both = loop_steering.Hyperparameters(label_schedule=(0.15, 0.5), label_subgoals=(0.25,))
    paths = {loop_steering.label_path(root, output, hp, 0) for hp in (direct, scheduled, both)}
    assert len(paths) == 3
    assert loop_steering.label_path(root, output, scheduled, 0).name.endswith("_schedule0.15-0.5.npz")
    # the subgoals fill the scheduled set, not the direct one
    assert loop_steering.label_path(root, output, both, 0, subgoals=False) == loop_steering.label_path(
        root, output, scheduled, 0
    )
    for bad in (["0", "0.5"], ["0.15", "0"], ["0.15", "1.5"]):
        with pytest.raises(SystemExit):
            loop_steering.main(["--quick", "--output-root", str(tmp_path), "--subgoal-schedule", *bad])
    assert not any(tmp_path.iterdir())


def test_the_piece_basis_is_chebyshev_of_the_angle_within_its_piece() -> None:
    import torch

    from underactuated2r.evaluation.loop_policy import PIECES, piece_basis

    rng = np.random.default_rng(0)
    degree = 7
    for index, (low, high) in enumerate(PIECES):
        magnitude = rng.uniform(low, high, 20)
        theta2 = magnitude * rng.choice([-1.0, 1.0], 20)
        basis = piece_basis(torch.tensor(theta2), degree).numpy().reshape(20, len(PIECES), degree + 1)
        expected = np.polynomial.chebyshev.chebvander(2 * (magnitude - low) / (high - low) - 1, degree)
        np.testing.assert_allclose(basis[:, index], expected, atol=1e-12)
        others = [j for j in range(len(PIECES)) if j != index]
        assert not basis[:, others].any()


def test_the_least_squares_local_fit_pins_smooth_loops_and_gains_to_high_precision() -> None:
    import loop_steering
    import torch

    model, _ = loop_steering.make_model(0)
    theta2 = loop_steering.piece_angles(60)
    check_angles = loop_steering.piece_angles(17)

    def smooth(t: torch.Tensor) -> dict[str, torch.Tensor]:  # loops and gains of a made-up smooth family
        k = torch.arange(1, 7, dtype=torch.float64)
        loop = 0.3 * torch.sin(k * t[:, None]) / k
        gain = torch.cos(t[:, None, None] * torch.arange(24, dtype=torch.float64).reshape(6, 4) / 10)
        return {"theta2": t, "loop": loop, "gain": gain}

    fit = loop_steering.fit_local(model, smooth(theta2), smooth(check_angles))
    assert fit["loop_error_max"] < 1e-5 and fit["gain_relative_rms"] < 1e-4
    loop, _ = model.policy.mlp_extractor.loop_and_gain(-check_angles.float())
    np.testing.assert_allclose(loop.detach().double().numpy(), -smooth(check_angles)["loop"].numpy(), atol=1e-5)


def test_the_actor_is_odd_under_the_mirror_and_holds_still_inside_the_hold_radius(model) -> None:
    import torch

    actor = model.policy.mlp_extractor
    state, target = [0.2, 0.75, 0.3, -0.4], [0.3, 0.8]
    mirrored = [-v for v in state], [-v for v in target]
    obs = torch.tensor(np.stack([observation(state, target), observation(*mirrored)]))
    action = actor.forward_actor(obs)
    assert action[0].abs().max() > 1e-3
    np.testing.assert_allclose(action[1].detach().numpy(), -action[0].detach().numpy(), atol=1e-6)
    inside = 0.5 * actor.hold_radius
    outside = 2.0 * actor.hold_radius
    near = torch.tensor(np.stack([observation([0.3, 0.8 - inside, 0.0, 0.0], target),
                                  observation([0.3, 0.8 - outside, 0.0, 0.0], target)]))  # fmt: skip
    held = actor.forward_actor(near)
    assert not held[0].any() and held[1].abs().max() > 1e-4


def test_labels_made_by_forked_workers_equal_the_serial_ones_and_record_their_cpu_time(tmp_path: Path) -> None:
    import cycle_gradient
    import loop_steering
    import torch

    from underactuated2r.envs.cycle import Underactuated2RCycleEnv

    cycle = cycle_gradient.TorchCycle(Underactuated2RCycleEnv(**cycle_gradient.LOOP_ENV_KWARGS))
    family = loop_steering.family_for(cycle, ROOT / "baselines" / "models" / "loop_cycle")
    x, target = cycle_gradient.tasks_tensor(3, 4321, 0.05)
    serial = loop_steering.continuation(cycle, family, x, target, workers=1, chunk=2, steps=3)
    forked = loop_steering.continuation(cycle, family, x, target, workers=2, chunk=2, steps=3)
    assert torch.equal(serial[0], forked[0]) and torch.equal(serial[1], forked[1])

    path = tmp_path / "labels.npz"
    made = loop_steering._labelled(path, lambda: (x, target, *serial))
    again = loop_steering._labelled(path, lambda: pytest.fail("a cached label file is made again"))
    assert made["cpu_time_s"] >= 0.0 and again["cpu_time_s"] == made["cpu_time_s"]
    assert len(made["x"]) == int(serial[1].sum())
    np.testing.assert_array_equal(made["actions"].numpy(), serial[0][serial[1]].numpy())


def test_the_learned_steering_report_pools_success_by_the_band_of_the_target_angle() -> None:
    import math

    benchmarks = str(ROOT / "benchmarks")
    sys.path.insert(0, benchmarks)  # the script imports its sibling ``common``
    try:
        import learned_steering
    finally:
        sys.path.remove(benchmarks)

    band_edges = [low for low, _ in learned_steering.ANGLE_BANDS]
    assert band_edges == sorted(band_edges) and learned_steering.ANGLE_BANDS[-1][1] == pytest.approx(math.pi)
    per_seed = {
        "loop_cycle/seed0": {"target_theta2": [0.5, 1.0, 2.0, 2.9], "success_0.1rad": [1.0, 0.0, 1.0, 0.0],
                             "success_0.01rad": [1.0, 0.0, 0.0, 0.0]},
        "loop_cycle/seed1": {"target_theta2": [0.7, 2.2, 2.6, 3.0], "success_0.1rad": [1.0, 1.0, 1.0, 1.0],
                             "success_0.01rad": [1.0, 1.0, 0.0, 1.0]},
        "apg_cycle/seed0": {"target_theta2": [0.1], "success_0.1rad": [0.0], "success_0.01rad": [0.0]},
    }  # fmt: skip
    rows = {(e["agent"], e["band"][0]): e for e in learned_steering.success_by_angle(per_seed)}
    first, second, third = (rows[("loop_cycle", low)] for low in band_edges)
    assert (first["episodes"], second["episodes"], third["episodes"]) == (3, 2, 3)
    assert first["success_0.01rad"] == pytest.approx(2 / 3) and second["success_0.01rad"] == pytest.approx(0.5)
    assert third["success_0.1rad"] == pytest.approx(2 / 3) and third["success_0.01rad"] == pytest.approx(1 / 3)
    assert rows[("apg_cycle", 0.0)]["episodes"] == 1 and math.isnan(
        rows[("apg_cycle", band_edges[1])]["success_0.1rad"]
    )


def test_more_dagger_rounds_on_a_finished_seed_end_where_a_run_with_them_from_the_start_ends(tmp_path: Path) -> None:
    import shutil
    from dataclasses import replace

    import loop_steering
    import torch

    family = ROOT / "baselines" / "models" / "loop_cycle" / "loop_family.pt"
    for root in ("extended", "direct"):
        (tmp_path / root).mkdir()
        shutil.copy(family, tmp_path / root / "loop_family.pt")
    one = replace(loop_steering.Hyperparameters.quick(), iterations=0)  # rounds come last only without APG
    two = replace(one, dagger_rounds=2)
    assert loop_steering.extendable_rounds(None, replace(two, iterations=4), tmp_path) is None
    assert loop_steering.extendable_rounds(None, two, tmp_path) is None
    first = loop_steering.train(0, tmp_path / "extended" / "seed0", one, "test")
    assert (tmp_path / "extended" / "seed0" / "dagger0.npz").is_file()  # kept, for later rounds
    assert loop_steering.extendable_rounds(first, two, tmp_path / "extended" / "seed0") == 1
    assert (
        loop_steering.extendable_rounds(first, replace(two, bc_iterations=6), tmp_path / "extended" / "seed0") is None
    )
    extended = loop_steering.train(0, tmp_path / "extended" / "seed0", two, "test")
    direct = loop_steering.train(0, tmp_path / "direct" / "seed0", two, "test")
    assert [r["round"] for r in extended["dagger"]] == [1, 2] == [r["round"] for r in direct["dagger"]]
    assert extended["budget"]["simulated_cycles"] == direct["budget"]["simulated_cycles"]
    assert extended["budget"]["simulated_cycles"] > first["budget"]["simulated_cycles"]
    assert extended["budget"]["cpu_time_s"] >= first["budget"]["cpu_time_s"]
    models = []
    for root in ("extended", "direct"):
        model, _ = loop_steering.make_model(0, two)
        model.set_parameters(str(tmp_path / root / "seed0" / "model.zip"), device="cpu")
        models.append(model.policy.state_dict())
    assert models[0].keys() == models[1].keys()
    for key in models[0]:
        torch.testing.assert_close(models[0][key], models[1][key], rtol=0, atol=0, msg=key)
    saved = (tmp_path / "extended" / "seed0" / "model.zip").stat().st_mtime_ns
    again = loop_steering.train(0, tmp_path / "extended" / "seed0", two, "test")
    assert again["dagger"] == extended["dagger"] and again["budget"] == extended["budget"]
    assert (tmp_path / "extended" / "seed0" / "model.zip").stat().st_mtime_ns == saved  # already trained


def test_the_learned_steering_report_splits_missed_episodes_by_how_they_end() -> None:
    from types import SimpleNamespace

    benchmarks = str(ROOT / "benchmarks")
    sys.path.insert(0, benchmarks)
    try:
        import learned_steering
    finally:
        sys.path.remove(benchmarks)

    # One episode of 3 cycles of 2 steps: rest, 0.3 rad off with the passive joint at 7 rad/s, then 0.2 rad off.
    target = np.array([0.5, 1.0])
    states = np.zeros((7, 4))
    states[:, :2] = target
    states[2, :] = [0.5, 1.3, 0.0, 7.0]
    states[3, 3] = 50.0  # inside a cycle: not a cycle start, so not counted
    states[4, :] = [0.5, 0.8, 0.0, -1.0]
    record = SimpleNamespace(task=SimpleNamespace(target=target), states=states)
    starts = learned_steering.cycle_starts([record], steps=2)
    assert starts["first_cycle_error"] == [pytest.approx(0.3)]
    assert starts["peak_cycle_start_speed2"] == [pytest.approx(7.0)]

    per_seed = {
        "loop_cycle/seed0": {
            "success_0.01rad": np.array([1.0, 0.0, 0.0, 0.0]),
            "final_error": np.array([1e-3, 0.05, 0.05, 1.5]),
            "peak_cycle_start_speed2": np.array([0.1, 9.0, 0.2, 0.3]),
            "first_cycle_error": np.array([0.02, 0.4, 0.1, 0.6]),
        }
    }
    (modes,) = learned_steering.failure_modes(per_seed)
    assert (modes["episodes"], modes["failed"]) == (4, 3)
    # The runaway is counted as such even though it ended within 0.1 rad.
    assert (modes["ran_away"], modes["ended_within_0.1rad"], modes["other"]) == (1, 1, 1)
    assert modes["first_cycle_error_median_success"] == pytest.approx(0.02)
    assert modes["first_cycle_error_median_failed"] == pytest.approx(0.4)
