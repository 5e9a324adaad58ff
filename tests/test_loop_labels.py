"""Branch-consistent labels of ``baselines/loop_labels.py``: loops end at rest, and continuation keeps one branch."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import underactuated2r

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason='torch and SB3 are the "rl" extra'
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "baselines"))
THETA2 = 0.785


@pytest.fixture(scope="module")
def setup():
    import cycle_gradient as cg
    import loop_labels as ll
    import torch

    from underactuated2r.envs.cycle import Underactuated2RCycleEnv

    torch.set_num_threads(1)
    cycle = cg.TorchCycle(Underactuated2RCycleEnv(**cg.LOOP_ENV_KWARGS))
    seed = ll._expert_seed(cycle, THETA2)
    family = ll.LoopFamily(torch.tensor([THETA2], dtype=torch.float64), seed[None])
    return cg, ll, cycle, family


def cycle_end(action: np.ndarray, start: list[float], target: list[float]) -> np.ndarray:
    """The cycle-end (e1, e2, dtheta1, dtheta2) of ``Underactuated2RCycle-v0`` under ``action``: the env, not torch."""
    import cycle_gradient as cg

    env = gym.make(underactuated2r.CYCLE_ENV_ID, **cg.LOOP_ENV_KWARGS)
    env.reset(seed=0, options={"initial_state": start, "target": target})
    _, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    env.close()
    assert info["clipped_steps"] == 0
    return np.concatenate([info["error"], info["state"][2:]])


def test_a_loop_is_a_full_size_maneuver_that_ends_at_rest_at_the_target(setup) -> None:
    import torch

    _cg, _ll, cycle, family = setup
    v, residual = family.at(cycle, torch.tensor([THETA2], dtype=torch.float64))
    assert float(residual[0]) < 1e-8
    loop = v[0].numpy()
    assert np.linalg.norm(loop) > 0.05
    rest = [0.0, THETA2, 0.0, 0.0]
    np.testing.assert_allclose(cycle_end(loop, rest, [0.0, THETA2]), 0.0, atol=2e-5)
    # the same shape at a third of the size cannot end at rest: small maneuvers push the passive joint one way
    small = cycle_end(loop / 3.0, rest, [0.0, THETA2])
    assert abs(small[1]) > 1e-3 or abs(small[3]) > 1e-3


def test_the_mirror_loop_ends_at_rest_at_the_mirrored_target(setup) -> None:
    import torch

    _cg, _ll, cycle, family = setup
    v, _ = family.at(cycle, torch.tensor([THETA2, -THETA2], dtype=torch.float64), iterations=0)
    np.testing.assert_allclose(v[1].numpy(), -v[0].numpy(), atol=0)
    polished, _ = family.at(cycle, torch.tensor([THETA2, -THETA2], dtype=torch.float64))
    np.testing.assert_allclose(cycle_end(polished[1].numpy(), [0.0, -THETA2, 0.0, 0.0], [0.0, -THETA2]), 0.0, atol=2e-5)
    np.testing.assert_allclose(polished[1].numpy(), -polished[0].numpy(), atol=1e-5)


def test_continuation_labels_end_at_the_target_and_stay_on_the_loops_branch(setup) -> None:
    import torch

    _cg, ll, cycle, family = setup
    loop, _ = family.at(cycle, torch.tensor([THETA2], dtype=torch.float64))
    errors = [(0.0, 3e-3), (0.0, -3e-3), (0.02, -0.04), (-0.05, 0.05)]
    target = torch.tensor([[0.4, THETA2]] * len(errors), dtype=torch.float64)
    x = torch.tensor([[0.4 - e1, THETA2 - e2, 0.0, 0.0] for e1, e2 in errors], dtype=torch.float64)
    v, valid = ll.continuation_labels(cycle, family, x, target)
    assert bool(valid.all())
    for i, (e1, e2) in enumerate(errors):
        end = cycle_end(v[i].numpy(), x[i].tolist(), target[i].tolist())
        np.testing.assert_allclose(end, 0.0, atol=5e-5)
        # one branch through zero error: the label moves from the loop in proportion to the error
        change = float((v[i] - loop[0]).norm())
        assert 1e-4 < change < 40.0 * math.hypot(e1, e2)


def test_the_conditioned_seed_is_a_loop_whose_first_order_contracts_better_than_the_experts(setup) -> None:
    import torch

    _cg, ll, cycle, family = setup
    angle = torch.tensor([THETA2], dtype=torch.float64)
    expert_loop, _ = family.at(cycle, angle)
    conditioned = ll._conditioned_seed(cycle, expert_loop[0], THETA2, candidates=48)
    np.testing.assert_allclose(cycle_end(conditioned.numpy(), [0.0, THETA2, 0.0, 0.0], [0.0, THETA2]), 0.0, atol=2e-5)
    scores = ll.first_order_score(cycle, torch.stack([expert_loop[0], conditioned]), angle.repeat(2))
    assert float(scores[1]) < 0.5
    assert float(scores[1]) < float(scores[0])
    # the gain a small error needs shrinks with the conditioning
    _jacobians, gains = ll.first_order_gain(cycle, torch.stack([expert_loop[0], conditioned]), angle.repeat(2))
    assert float(gains[1].norm()) < float(gains[0].norm())


def test_where_the_continuation_folds_a_subgoal_label_ends_at_rest_part_of_the_way(setup) -> None:
    """Large errors without a direct label get one that stops the passive joint at rest nearer the target."""
    import loop_steering
    import torch

    cg, ll, cycle, _ = setup
    family = loop_steering.family_for(cycle, loop_steering.MODELS / "loop_cycle")
    # development tasks (generator seed 4242): the first folds on the way to the target, the second does not
    x = torch.tensor([[0.5650923301072748, -2.7968676446351886, 0.0, 0.0],
                      [-1.5530990399900408, 2.9211039509018377, 0.0, 0.0]], dtype=torch.float64)  # fmt: skip
    target = torch.tensor([[1.3837751987312847, -2.3703035292498127], [-0.9217249357127804, 2.6017307102671507]],
                          dtype=torch.float64)  # fmt: skip
    direct, direct_valid = ll.continuation_labels(cycle, family, x, target)
    assert direct_valid.tolist() == [False, True]
    v, valid = ll.continuation_labels(cycle, family, x, target, subgoals=(0.5, 0.25))
    assert valid.tolist() == [True, True]
    np.testing.assert_array_equal(v[1].numpy(), direct[1].numpy())
    # on the env: joint 1 at rest at its target, the passive joint at rest at one of the subgoals
    end = cycle_end(v[0].numpy(), x[0].tolist(), target[0].tolist())
    np.testing.assert_allclose(end[[0, 2, 3]], 0.0, atol=5e-5)
    to_go = float(cg.wrap(target[0, 1] - x[0, 1]))
    left = [float(cg.wrap(target[0, 1] - ll.passive_subgoal(x[:1], target[:1], f)[0, 1])) for f in (0.5, 0.25)]
    np.testing.assert_allclose(left, [0.5 * to_go, 0.75 * to_go])
    assert min(abs(end[1] - s) for s in left) < 5e-5


def test_scheduled_fraction_is_whole_within_reach_and_falls_continuously_to_the_floor(setup) -> None:
    import torch

    _cg, ll, _cycle, _ = setup
    target = torch.tensor([[0.3, 1.0]], dtype=torch.float64).repeat(6, 1)
    distance = torch.tensor([0.0, 0.1, 0.2, 0.4, 3.0, 0.4 + 2.0 * math.pi], dtype=torch.float64)
    x = torch.cat([target[:, :1], target[:, 1:] - distance[:, None], torch.zeros(6, 2, dtype=torch.float64)], dim=1)
    f = ll.scheduled_fraction(x, target, reach=0.2, floor=0.5).numpy()
    np.testing.assert_allclose(f[:3], 1.0)
    np.testing.assert_allclose(f[[3, 4]], 0.5 + 0.5 * 0.2 / np.array([0.4, 3.0]))
    np.testing.assert_allclose(f[5], f[3])  # the distance is the wrapped one
    for reach, floor, field in ((0.0, 0.5, "reach"), (0.2, 0.0, "floor"), (0.2, 1.5, "floor")):
        with pytest.raises(ValueError, match=field):
            ll.scheduled_fraction(x, target, reach=reach, floor=floor)


def test_a_scheduled_label_ends_at_rest_at_its_subgoal_and_is_continuous_across_the_reach(setup) -> None:
    """Unlike the subgoals tried where a direct label fails, the schedule does not jump: labels either side of the reach agree."""
    import loop_steering
    import torch

    cg, ll, cycle, _ = setup
    family = loop_steering.family_for(cycle, loop_steering.MODELS / "loop_cycle")
    target = torch.tensor([[-0.9217249357127804, 2.6017307102671507]], dtype=torch.float64)
    reach, floor = 0.15, 0.5
    # the passive joint 0.32 rad from its target (beyond the reach), then just inside and just outside it
    starts = [[-1.5530990399900408, 2.9211039509018377, 0.0, 0.0]]
    starts += [[-1.3, float(target[0, 1]) + reach + side, 0.0, 0.0] for side in (-1e-6, 1e-6)]
    x = torch.tensor(starts, dtype=torch.float64)
    v, valid = ll.continuation_labels(cycle, family, x, target.repeat(3, 1), schedule=(reach, floor))
    assert valid.tolist() == [True, True, True]
    end = cycle_end(v[0].numpy(), x[0].tolist(), target[0].tolist())
    subgoal = ll.passive_subgoal(x[:1], target, ll.scheduled_fraction(x[:1], target, reach, floor))
    np.testing.assert_allclose(end[[0, 2, 3]], 0.0, atol=5e-5)
    np.testing.assert_allclose(end[1], float(cg.wrap(target[0, 1] - subgoal[0, 1])), atol=5e-5)
    assert abs(end[1]) > 0.05  # stopped short of the target: the subgoal is a real one
    assert float((v[1] - v[2]).norm()) < 1e-4
