"""The loop-steering policy: an SB3 actor-critic policy whose actor is a loop, a gain and a residual network.

Near the target every cycle of ``Underactuated2RCycle-v0`` (``joint1_to_target=True``) that
corrects a small error is a full-size maneuver: a *loop* ``L(theta2)`` that starts and ends
at rest at the target, changed in proportion to the error (``baselines/loop_labels.py``).
The actor has that shape:

    v = L(theta2_target) + G(theta2_target) @ eps + R(features)

- ``L`` (6 outputs) and ``G`` (6 x 4 outputs) are networks of the target's passive-joint
  angle ``theta2`` alone (from its ``cos`` and ``sin``, observation features 8 and 9),
  one-dimensional functions a network learns precisely. The loops are smooth in ``theta2``
  between the singular angles ``k pi / 2``, on one branch each side of ``BRANCH_SWITCH``, and
  the mirror symmetry of the arm, ``(theta1, theta2, u) -> (-theta1, -theta2, -u)``, makes
  ``L`` odd and ``G`` even in ``theta2``. So both networks see ``|theta2|`` and which of
  those pieces it lies in (``angle_features``), and ``L`` is multiplied by the sign of
  ``theta2``;
- ``eps = (e1, e2, w dtheta1, w dtheta2)``: the wrapped errors (rad) and the speeds
  (rad/s) times ``speed_weight`` (s) at the cycle start, shortened to at most
  ``local_radius`` (the first order holds only for small errors; beyond it ``G @ eps``
  would ask for maneuvers far outside the box);
- ``R`` is a network of ``loop_features`` (``underactuated2r.evaluation.features``) for the
  large errors where the first-order change ``G @ eps`` is not enough. Its last layer
  starts at zero.

The action is ``v`` itself (SB3's ``action_net`` is the identity and is not trained), so the
deterministic action is one forward pass of these three networks: no solver and no table
runs at decision time. The critic is a plain MLP of the 12 features (used only when SB3 trains
the policy further). It needs ``torch`` (the ``rl`` extra).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from underactuated2r.evaluation.features import loop_features

__all__ = ["BRANCH_SWITCH", "LoopActor", "LoopSteeringPolicy", "angle_features", "error_vector"]

ACTION_DIM = 6
ERROR_DIM = 4
#: |theta2| (rad) beyond which the folded arm's loops come from a second branch (``baselines/loop_labels.py``).
BRANCH_SWITCH = 2.5


def angle_features(theta2: torch.Tensor) -> torch.Tensor:
    """``(|theta2| - pi/2, [|theta2| > pi/2], [|theta2| > BRANCH_SWITCH])``, shape ``(..., 3)``: the piece and the place in it."""
    magnitude = theta2.abs()
    return torch.stack(
        [
            magnitude - 0.5 * math.pi,
            (magnitude > 0.5 * math.pi).to(theta2.dtype),
            (magnitude > BRANCH_SWITCH).to(theta2.dtype),
        ],
        dim=-1,
    )


def error_vector(observation: torch.Tensor, speed_scale: float, speed_weight: float) -> torch.Tensor:
    """``eps = (e1, e2, w dtheta1, w dtheta2)`` of the 12 standard features, shape ``(..., 4)``."""
    errors = observation[..., 10:12] * math.pi
    speeds = observation[..., 4:6] * (speed_scale * speed_weight)
    return torch.cat([errors, speeds], dim=-1)


def _mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inputs, width), nn.Tanh()]
        inputs = width
    layers.append(nn.Linear(inputs, outputs))
    return nn.Sequential(*layers)


class LoopActor(nn.Module):
    """``L(theta2) + G(theta2) @ eps + R(features)`` with a value MLP beside it (SB3's ``mlp_extractor`` slot)."""

    def __init__(
        self,
        speed_scale: float = 10.0,
        speed_weight: float = 0.2,
        loop_arch: tuple[int, ...] = (64, 64),
        residual_arch: tuple[int, ...] = (256, 256),
        value_arch: tuple[int, ...] = (64, 64),
        feature_gain: float = 10.0,
        local_radius: float = 0.05,
    ) -> None:
        super().__init__()
        self.speed_scale, self.speed_weight, self.feature_gain = speed_scale, speed_weight, feature_gain
        self.local_radius = local_radius
        self.loop = _mlp(3, loop_arch, ACTION_DIM)
        self.gain = _mlp(3, loop_arch, ACTION_DIM * ERROR_DIM)
        self.residual = _mlp(6, residual_arch, ACTION_DIM)
        nn.init.zeros_(self.residual[-1].weight)
        nn.init.zeros_(self.residual[-1].bias)
        self.value = nn.Sequential(_mlp(12, value_arch[:-1], value_arch[-1]), nn.Tanh())
        self.latent_dim_pi, self.latent_dim_vf = ACTION_DIM, value_arch[-1]

    def loop_and_gain(self, theta2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``L(theta2)`` ``(..., 6)`` and ``G(theta2)`` ``(..., 6, 4)``."""
        features = angle_features(theta2)
        sign = torch.where(theta2 < 0, -1.0, 1.0).to(theta2.dtype)[..., None]
        gain = self.gain(features).reshape(*theta2.shape, ACTION_DIM, ERROR_DIM)
        return sign * self.loop(features), gain

    def local(self, observation: torch.Tensor) -> torch.Tensor:
        """``L + G @ eps`` (``eps`` shortened to ``local_radius``): the loop and its first-order change, without the residual."""
        loop, gain = self.loop_and_gain(torch.atan2(observation[..., 9], observation[..., 8]))
        eps = error_vector(observation, self.speed_scale, self.speed_weight)
        size = eps.norm(dim=-1, keepdim=True)
        eps = eps * torch.clamp(self.local_radius / (size + 1e-12), max=1.0)
        return loop + (gain @ eps[..., None])[..., 0]

    def forward_actor(self, observation: torch.Tensor) -> torch.Tensor:
        residual = self.residual(loop_features(observation, self.speed_scale, self.feature_gain))
        return self.local(observation) + residual

    def forward_critic(self, observation: torch.Tensor) -> torch.Tensor:
        return self.value(observation)

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(observation), self.forward_critic(observation)


class LoopSteeringPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` with ``LoopActor`` as its extractor and an identity ``action_net``.

    Use it as ``PPO(LoopSteeringPolicy, cycle_env, policy_kwargs={"actor_kwargs": {...}})``
    on the 12-feature observation (SB3's default ``FlattenExtractor`` passes it through).
    """

    def __init__(self, *args: Any, actor_kwargs: dict[str, Any] | None = None, **kwargs: Any) -> None:
        self.actor_kwargs = dict(actor_kwargs or {})
        super().__init__(*args, **kwargs)
        with torch.no_grad():  # after SB3's orthogonal initialisation, which would overwrite both
            self.action_net.weight.copy_(torch.eye(ACTION_DIM))
            self.action_net.bias.zero_()
            self.mlp_extractor.residual[-1].weight.zero_()
            self.mlp_extractor.residual[-1].bias.zero_()
        self.action_net.requires_grad_(False)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = LoopActor(**self.actor_kwargs)  # type: ignore[assignment]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_kwargs"] = self.actor_kwargs
        return data
