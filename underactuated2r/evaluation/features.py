"""Homogeneous steering features: an SB3 features extractor for cycle-level policies of the standard observation.

The arm is not small-time locally controllable: near the target, the motion that removes
an error ``rho`` has an amplitude of order ``sqrt(rho)`` (the passive joint moves through
the Lie bracket, quadratically in the amplitude). A plain network of the 12 standard
features sees a small error as a small input and answers with a small, proportionally
shrinking action, which stalls. ``SteeringFeatures`` appends the error's direction and its
size on the scales the steering needs, ``sqrt(rho)`` and ``log(rho)``, so one network can
serve every error from 1 rad to the success tolerance. It is a fixed function of the
observation (no parameters), part of the policy, and it needs ``torch`` (the ``rl`` extra).

``LoopFeatures`` serves the other formulation, where every correction near the target is a
full-size loop plus a small change (``baselines/loop_steering.py``): the action is then a
smooth function of the error through zero, and the features are too. They drop the absolute
``theta1`` (the arm has no gravity, so nothing depends on it) and give the errors and
speeds in rad and rad/s times a gain, so that a tenth of a radian is an input of order 1.
"""

from __future__ import annotations

import math

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from underactuated2r._validate import positive

__all__ = ["LoopFeatures", "SteeringFeatures", "loop_features", "steering_features"]

#: Extra features after the 12 standard ones.
EXTRA_FEATURES = ("e1_dir", "e2_dir", "dtheta1_dir", "dtheta2_dir", "sqrt_rho", "log_rho")


def steering_features(
    observation: torch.Tensor, speed_scale: float = 10.0, speed_weight: float = 0.5, floor: float = 1e-6
) -> torch.Tensor:
    """The 12 standard features followed by ``EXTRA_FEATURES``, shape ``(..., 18)``.

    ``rho = sqrt(e1^2 + e2^2 + (w dtheta1)^2 + (w dtheta2)^2 + floor^2)`` with the wrapped
    errors (rad, from features 10 and 11), the speeds (rad/s, features 4 and 5 times
    ``speed_scale``) and ``w = speed_weight`` (s). The direction is ``(e1, e2, w dtheta1,
    w dtheta2) / rho``.
    """
    errors = observation[..., 10:12] * math.pi
    speeds = observation[..., 4:6] * speed_scale * speed_weight
    vector = torch.cat([errors, speeds], dim=-1)
    rho = torch.sqrt((vector**2).sum(dim=-1, keepdim=True) + floor**2)
    return torch.cat([observation, vector / rho, torch.sqrt(rho), torch.log(rho)], dim=-1)


class SteeringFeatures(BaseFeaturesExtractor):
    """``steering_features`` as an SB3 features extractor (``policy_kwargs={"features_extractor_class": ...}``).

    Args:
        observation_space: the standard 12-feature ``Box``.
        speed_scale: the env's ``speed_scale`` (rad/s).
        speed_weight: the time (s) that weighs speeds against angles in ``rho``.
    """

    def __init__(self, observation_space: spaces.Box, speed_scale: float = 10.0, speed_weight: float = 0.5) -> None:
        if observation_space.shape != (12,):
            raise ValueError(f"observation_space must have shape (12,), got {observation_space.shape}")
        speed_scale, speed_weight = positive("speed_scale", speed_scale), positive("speed_weight", speed_weight)
        super().__init__(observation_space, features_dim=12 + len(EXTRA_FEATURES))
        self.speed_scale, self.speed_weight = speed_scale, speed_weight

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return steering_features(observations, self.speed_scale, self.speed_weight)


#: The features of ``loop_features``.
LOOP_FEATURES = ("cos_theta2", "sin_theta2", "e1", "e2", "dtheta1", "dtheta2")


def loop_features(observation: torch.Tensor, speed_scale: float = 10.0, gain: float = 10.0) -> torch.Tensor:
    """``LOOP_FEATURES`` of the 12 standard features, shape ``(..., 6)``.

    ``cos`` and ``sin`` of ``theta2`` (features 2 and 3), then ``gain`` times the wrapped
    errors (rad, features 10 and 11 times pi) and the speeds (rad/s, features 4 and 5 times
    ``speed_scale``). Invariant to ``theta1`` and to the target's ``theta1`` at a fixed error.
    """
    errors = observation[..., 10:12] * math.pi
    speeds = observation[..., 4:6] * speed_scale
    return torch.cat([observation[..., 2:4], gain * errors, gain * speeds], dim=-1)


class LoopFeatures(BaseFeaturesExtractor):
    """``loop_features`` as an SB3 features extractor.

    Args:
        observation_space: the standard 12-feature ``Box``.
        speed_scale: the env's ``speed_scale`` (rad/s).
        gain: the factor on errors (rad) and speeds (rad/s).
    """

    def __init__(self, observation_space: spaces.Box, speed_scale: float = 10.0, gain: float = 10.0) -> None:
        if observation_space.shape != (12,):
            raise ValueError(f"observation_space must have shape (12,), got {observation_space.shape}")
        speed_scale, gain = positive("speed_scale", speed_scale), positive("gain", gain)
        super().__init__(observation_space, features_dim=len(LOOP_FEATURES))
        self.speed_scale, self.gain = speed_scale, gain

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return loop_features(observations, self.speed_scale, self.gain)
