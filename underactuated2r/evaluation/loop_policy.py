"""The loop-steering policy: an SB3 actor-critic policy whose actor is a loop, a gain and a residual network.

Near the target every cycle of ``Underactuated2RCycle-v0`` (``joint1_to_target=True``) that
corrects a small error is a full-size maneuver: a *loop* ``L(theta2)`` that starts and ends
at rest at the target, changed in proportion to the error (``baselines/loop_labels.py``).
The actor has that shape:

    v = L(theta2_target) + G(theta2_target) @ eps + R(eps, theta2_target)

- ``L`` (6 outputs) and ``G`` (6 x 4 outputs) are functions of the target's passive-joint
  angle alone. The loops are smooth in ``theta2`` between the singular angles ``k pi / 2``,
  on one branch each side of ``BRANCH_SWITCH``, and the mirror symmetry of the arm,
  ``(theta1, theta2, u) -> (-theta1, -theta2, -u)``, makes ``L`` odd and ``G`` even in
  ``theta2``. Both are linear layers on a fixed basis of ``|theta2|``: the Chebyshev
  polynomials up to ``degree`` on each of the three pieces (``PIECES``). They must be
  precise: a loop off by ``delta`` ends every cycle ``J_v delta`` from the target, a steady
  error the gain cannot remove, so ``delta`` must stay near 1e-4 where a tanh MLP trained by
  Adam stalls near 1e-3. A least-squares fit on the basis reaches 1e-5.
- ``eps = (e1, e2, w dtheta1, w dtheta2)``: the wrapped errors (rad) and the speeds
  (rad/s) times ``speed_weight`` (s) at the cycle start, shortened to at most
  ``local_radius`` in ``G @ eps`` (the first order holds only for small errors).
- ``R`` is an MLP for the large errors, where ``G @ eps`` is not enough, of the mirrored
  error ``s eps`` and the target's place in its piece (``s`` the sign of ``theta2``), its
  output times ``s``: odd like ``L``. Its last layer starts at zero. It fades inside
  ``residual_radius``, as ``r^4 / (r^4 + residual_radius^4)`` of ``r = |eps|``, so that the
  loop and the gain alone finish: the first order converges quadratically there, and any
  residual left at small errors would set a floor as an error in ``L`` does.
- Inside ``hold_radius`` (``|eps|``, default 1e-3) the action is zero: a zero action from
  rest holds the arm at rest, and a loop would take it out of the tolerance for a cycle
  to correct an error the tolerance already accepts.

The action is ``v`` itself (SB3's ``action_net`` is the identity and is not trained), so the
deterministic action is one forward pass: no solver and no table runs at decision time. The
critic is a plain MLP of the 12 features (used only when SB3 trains the policy further).
It needs ``torch`` (the ``rl`` extra).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

__all__ = ["BRANCH_SWITCH", "PIECES", "LoopActor", "LoopSteeringPolicy", "error_vector", "piece_basis"]

ACTION_DIM = 6
ERROR_DIM = 4
#: |theta2| (rad) beyond which the folded arm's loops come from a second branch (``baselines/loop_labels.py``):
#: the first branch's peak torque reaches 4.9 N m there, and the second exists from 2.48 rad on.
BRANCH_SWITCH = 2.53
#: The pieces of ``|theta2|`` (rad) on which the loops are smooth: between the singular angles
#: (outside the task distribution's 0.2 rad margin) and each side of ``BRANCH_SWITCH``.
PIECES = ((0.2, 0.5 * math.pi - 0.2), (0.5 * math.pi + 0.2, BRANCH_SWITCH), (BRANCH_SWITCH, math.pi - 0.2))


def piece_index(magnitude: torch.Tensor) -> torch.Tensor:
    """Which of ``PIECES`` each ``|theta2|`` belongs to (0, 1 or 2; the bands between pieces go to the nearer one)."""
    return (magnitude >= 0.5 * math.pi).long() + (magnitude >= BRANCH_SWITCH).long()


def piece_coordinate(magnitude: torch.Tensor) -> torch.Tensor:
    """``|theta2|`` mapped onto ``[-1, 1]`` across its piece (clamped outside it)."""
    index = piece_index(magnitude)
    low = torch.tensor([a for a, _ in PIECES], dtype=magnitude.dtype, device=magnitude.device)[index]
    high = torch.tensor([b for _, b in PIECES], dtype=magnitude.dtype, device=magnitude.device)[index]
    return (2.0 * (magnitude - low) / (high - low) - 1.0).clamp(-1.0, 1.0)


def piece_basis(theta2: torch.Tensor, degree: int) -> torch.Tensor:
    """Chebyshev polynomials ``T_0 .. T_degree`` of ``piece_coordinate(|theta2|)``, in the slot of its piece: ``(..., 3 (degree + 1))``."""
    magnitude = theta2.abs()
    s = piece_coordinate(magnitude)
    terms = [torch.ones_like(s), s]
    for _ in range(2, degree + 1):
        terms.append(2.0 * s * terms[-1] - terms[-2])
    chebyshev = torch.stack(terms[: degree + 1], dim=-1)
    one_hot = nn.functional.one_hot(piece_index(magnitude), len(PIECES)).to(theta2.dtype)
    return (one_hot[..., :, None] * chebyshev[..., None, :]).flatten(-2)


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
    """``L(theta2) + G(theta2) @ eps + R(eps, theta2)`` with a value MLP beside it (SB3's ``mlp_extractor`` slot)."""

    def __init__(
        self,
        speed_scale: float = 10.0,
        speed_weight: float = 0.2,
        degree: int = 32,
        residual_arch: tuple[int, ...] = (256, 256),
        value_arch: tuple[int, ...] = (64, 64),
        local_radius: float = 0.05,
        hold_radius: float = 1e-3,
        residual_radius: float = 0.03,
    ) -> None:
        super().__init__()
        self.speed_scale, self.speed_weight, self.degree = speed_scale, speed_weight, degree
        self.local_radius, self.hold_radius, self.residual_radius = local_radius, hold_radius, residual_radius
        features = len(PIECES) * (degree + 1)
        self.loop = nn.Linear(features, ACTION_DIM, bias=False)
        self.gain = nn.Linear(features, ACTION_DIM * ERROR_DIM, bias=False)
        self.residual = _mlp(ERROR_DIM + len(PIECES) + 1, residual_arch, ACTION_DIM)
        nn.init.zeros_(self.residual[-1].weight)
        nn.init.zeros_(self.residual[-1].bias)
        self.value = nn.Sequential(_mlp(12, value_arch[:-1], value_arch[-1]), nn.Tanh())
        self.latent_dim_pi, self.latent_dim_vf = ACTION_DIM, value_arch[-1]

    def loop_and_gain(self, theta2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``L(theta2)`` ``(..., 6)`` and ``G(theta2)`` ``(..., 6, 4)``."""
        basis = piece_basis(theta2, self.degree)
        sign = torch.where(theta2 < 0, -1.0, 1.0).to(theta2.dtype)[..., None]
        gain = self.gain(basis).reshape(*theta2.shape, ACTION_DIM, ERROR_DIM)
        return sign * self.loop(basis), gain

    @staticmethod
    def target_angle(observation: torch.Tensor) -> torch.Tensor:
        return torch.atan2(observation[..., 9], observation[..., 8])

    def local(self, observation: torch.Tensor) -> torch.Tensor:
        """``L + G @ eps`` (``eps`` shortened to ``local_radius``): the loop and its first-order change, without the residual."""
        loop, gain = self.loop_and_gain(self.target_angle(observation))
        eps = error_vector(observation, self.speed_scale, self.speed_weight)
        size = eps.norm(dim=-1, keepdim=True)
        eps = eps * torch.clamp(self.local_radius / (size + 1e-12), max=1.0)
        return loop + (gain @ eps[..., None])[..., 0]

    def residual_features(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The residual network's input ``(s eps, piece one-hot, piece coordinate)`` and the sign ``s``."""
        theta2 = self.target_angle(observation)
        sign = torch.where(theta2 < 0, -1.0, 1.0).to(observation.dtype)[..., None]
        magnitude = theta2.abs()
        one_hot = nn.functional.one_hot(piece_index(magnitude), len(PIECES)).to(observation.dtype)
        eps = error_vector(observation, self.speed_scale, self.speed_weight)
        return torch.cat([sign * eps, one_hot, piece_coordinate(magnitude)[..., None]], dim=-1), sign

    def residual_gate(self, observation: torch.Tensor) -> torch.Tensor:
        """``r^4 / (r^4 + residual_radius^4)`` of ``r = |eps|``, shape ``(..., 1)``: how much of ``R`` acts."""
        size = error_vector(observation, self.speed_scale, self.speed_weight).norm(dim=-1, keepdim=True)
        return size**4 / (size**4 + self.residual_radius**4)

    def forward_actor(self, observation: torch.Tensor) -> torch.Tensor:
        features, sign = self.residual_features(observation)
        action = self.local(observation) + self.residual_gate(observation) * sign * self.residual(features)
        hold = error_vector(observation, self.speed_scale, self.speed_weight).norm(dim=-1, keepdim=True)
        return torch.where(hold < self.hold_radius, torch.zeros_like(action), action)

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
