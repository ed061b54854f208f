"""The reward model r(s, a, s'): what the env pays for a step, for the reward-aware objective.

Survive's own objective needs no reward model; ``SurviveConfig(objective="reward")`` adds this one beside
the transition and danger models (the paper's future work: survival and reward together).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from survive.actions import Actions
from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class RewardModel(nn.Module):
    """One MLP on [normalized s, encoded a, normalized s'] that predicts the normalized reward.

    The next state is an input because the planner knows it (the transition model predicted it) and
    because many rewards are a function of it: the MuJoCo tasks pay the forward velocity that the next
    observation holds. Actions arrive in the agent's internal form (one-hot for discrete, [-1, 1]^d
    for a box).

    Args:
        obs_dim: state dimension.
        actions: the agent's action set (its encoding and candidate actions).
        hidden: hidden widths.
        generator: source of the initial weights.
    """

    candidates: torch.Tensor

    def __init__(self, obs_dim: int, actions: Actions, hidden: tuple[int, ...], generator: torch.Generator) -> None:
        super().__init__()
        self.actions = actions
        self.state_normalizer = Normalizer(obs_dim)
        self.reward_normalizer = Normalizer(1)
        self.network = StackedMLP(1, 2 * obs_dim + actions.input_dim, 1, hidden, generator)
        # a constant of the action space, not learned: left out of the state dict
        self.register_buffer(
            "candidates", torch.from_numpy(np.ascontiguousarray(actions.candidate_inputs())), persistent=False
        )

    def fit_normalizers(self, states: torch.Tensor, rewards: torch.Tensor) -> None:
        """Input and target statistics from the replay buffer: states (n, obs_dim), rewards (n,)."""
        self.state_normalizer.fit(states)
        self.reward_normalizer.fit(rewards[:, None])

    def _normalized(self, states: torch.Tensor, inputs: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        normalize = self.state_normalizer.normalize
        x = torch.cat([normalize(states), inputs, normalize(next_states)], dim=1)
        return self.network(x.unsqueeze(0))[0, :, 0]

    def forward(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Predicted rewards: (batch, obs_dim), (batch, *action_shape) internal, (batch, obs_dim) -> (batch,)."""
        normalized = self._normalized(states, self.actions.encode(actions), next_states)
        return self.reward_normalizer.denormalize(normalized[:, None])[:, 0]

    def loss(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor, rewards: torch.Tensor
    ) -> torch.Tensor:
        """Mean squared error on normalized rewards."""
        predicted = self._normalized(states, self.actions.encode(actions), next_states)
        return torch.mean((predicted - self.reward_normalizer.normalize(rewards[:, None])[:, 0]) ** 2)
