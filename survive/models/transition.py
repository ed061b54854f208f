"""Per-action transition models P^1..N: predict s_t+1 from s_t for every action at once."""

from __future__ import annotations

import torch
from torch import nn

from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class TransitionModel(nn.Module):
    """One MLP per discrete action, stacked; each predicts the normalized change of state.

    Following mbrl-lib, the networks see normalized states and predict normalized deltas
    (s_t+1 - s_t), which keeps targets of every dimension on one scale.

    Args:
        obs_dim: state dimension.
        n_actions: number of discrete actions (one network each).
        hidden: hidden widths of each network.
        generator: source of the initial weights.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...], generator: torch.Generator) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.state_normalizer = Normalizer(obs_dim)
        self.delta_normalizer = Normalizer(obs_dim)
        self.networks = StackedMLP(n_actions, obs_dim, obs_dim, hidden, generator)

    def fit_normalizers(self, states: torch.Tensor, next_states: torch.Tensor) -> None:
        """Set input and target statistics from transitions: both (n, obs_dim)."""
        self.state_normalizer.fit(states)
        self.delta_normalizer.fit(next_states - states)

    def _normalized_deltas(self, states: torch.Tensor) -> torch.Tensor:
        x = self.state_normalizer.normalize(states)
        return self.networks(x.unsqueeze(0).expand(self.n_actions, -1, -1))

    def predict_all(self, states: torch.Tensor) -> torch.Tensor:
        """Next state under every action: (batch, obs_dim) -> (n_actions, batch, obs_dim)."""
        return states + self.delta_normalizer.denormalize(self._normalized_deltas(states))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Next state under the given actions: (batch, obs_dim), (batch,) int64 -> (batch, obs_dim)."""
        return self.predict_all(states)[actions, torch.arange(len(states))]

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Mean squared error of each taken action's network on normalized deltas."""
        predicted = self._normalized_deltas(states)[actions, torch.arange(len(states))]
        target = self.delta_normalizer.normalize(next_states - states)
        return torch.mean((predicted - target) ** 2)
