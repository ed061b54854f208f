"""Transition models: predict s_t+1 from s_t for every candidate action at once.

Two kinds share one contract (``fit_normalizers``, ``predict_all``, ``forward``, ``loss``):

- :class:`PerActionTransitionModel`: the paper's P^1..N, one network per discrete action (stacked).
- :class:`ConditionedTransitionModel`: one network f(s, a) with the action as an input, for continuous
  and multi-dimensional actions (and, as an option, discrete ones, one-hot), so that its cost does not
  grow with the number of actions and every transition teaches it about every action.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from survive.actions import Actions
from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class _DeltaModel(nn.Module):
    """What both kinds share: following mbrl-lib, the networks see normalized states and predict
    normalized deltas (s_t+1 - s_t), which keeps targets of every dimension on one scale."""

    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.state_normalizer = Normalizer(obs_dim)
        self.delta_normalizer = Normalizer(obs_dim)

    def fit_normalizers(self, states: torch.Tensor, next_states: torch.Tensor) -> None:
        """Set input and target statistics from transitions: both (n, obs_dim)."""
        self.state_normalizer.fit(states)
        self.delta_normalizer.fit(next_states - states)

    def _targets(self, states: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """The transitions' normalized deltas, what the networks learn to predict: (n, obs_dim)."""
        return self.delta_normalizer.normalize(next_states - states)


class PerActionTransitionModel(_DeltaModel):
    """One MLP per discrete action, stacked; each predicts the normalized change of state.

    Args:
        obs_dim: state dimension.
        n_actions: number of discrete actions (one network each).
        hidden: hidden widths of each network.
        generator: source of the initial weights.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: tuple[int, ...], generator: torch.Generator) -> None:
        super().__init__(obs_dim)
        self.n_candidates = n_actions
        self.networks = StackedMLP(n_actions, obs_dim, obs_dim, hidden, generator)

    def _normalized_deltas(self, states: torch.Tensor) -> torch.Tensor:
        x = self.state_normalizer.normalize(states)
        return self.networks(x.unsqueeze(0).expand(self.n_candidates, -1, -1))

    def predict_all(self, states: torch.Tensor) -> torch.Tensor:
        """Next state under every action: (batch, obs_dim) -> (n_actions, batch, obs_dim)."""
        return states + self.delta_normalizer.denormalize(self._normalized_deltas(states))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Next state under the given actions: (batch, obs_dim), (batch,) int64 -> (batch, obs_dim)."""
        return self.predict_all(states)[actions, torch.arange(len(states))]

    @property
    def mlp(self) -> StackedMLP:
        """The networks trained, one member per action."""
        return self.networks

    def training_rows(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the loss compares, row by row: the network's input (n, obs_dim), the member that predicts
        it (n,) int64 (the taken action's network) and its target (n, obs_dim), the normalized delta."""
        return self.state_normalizer.normalize(states), actions, self._targets(states, next_states)

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Mean squared error of each taken action's network on normalized deltas."""
        predicted = self._normalized_deltas(states)[actions, torch.arange(len(states))]
        return torch.mean((predicted - self._targets(states, next_states)) ** 2)


class ConditionedTransitionModel(_DeltaModel):
    """f(s, a): one MLP on [normalized s, encoded a] that predicts the normalized change of state.

    Actions arrive in the agent's internal form (:mod:`survive.actions`): a discrete action is one-hot
    encoded, a box action is already in [-1, 1], so only states need normalizing.

    Args:
        obs_dim: state dimension.
        actions: the agent's action set (its encoding and candidate actions).
        hidden: hidden widths.
        generator: source of the initial weights.
    """

    candidates: torch.Tensor

    def __init__(self, obs_dim: int, actions: Actions, hidden: tuple[int, ...], generator: torch.Generator) -> None:
        super().__init__(obs_dim)
        self.actions = actions
        self.n_candidates = actions.n_candidates
        self.network = StackedMLP(1, obs_dim + actions.input_dim, obs_dim, hidden, generator)
        # a constant of the action space, not learned: left out of the state dict
        self.register_buffer(
            "candidates", torch.from_numpy(np.ascontiguousarray(actions.candidate_inputs())), persistent=False
        )

    def _input(self, states: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        """The network's input, [normalized s, the actions' inputs]: (n, obs_dim + input_dim)."""
        return torch.cat([self.state_normalizer.normalize(states), inputs], dim=1)

    def _normalized_deltas(self, states: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        return self.network(self._input(states, inputs).unsqueeze(0))[0]

    def _step(self, states: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        return states + self.delta_normalizer.denormalize(self._normalized_deltas(states, inputs))

    def predict_all(self, states: torch.Tensor) -> torch.Tensor:
        """Next state under every candidate action: (batch, obs_dim) -> (n_candidates, batch, obs_dim)."""
        k, batch = len(self.candidates), len(states)
        inputs = self.candidates.repeat_interleave(batch, dim=0)  # candidate-major rows
        return self._step(states.repeat(k, 1), inputs).reshape(k, batch, -1)

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Next state under the given internal actions: (batch, obs_dim), (batch, *action_shape) -> (batch, obs_dim)."""
        return self._step(states, self.actions.encode(actions))

    @property
    def mlp(self) -> StackedMLP:
        """The network trained, one member."""
        return self.network

    def training_rows(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the loss compares, row by row: the network's input [normalized s, encoded a] (n, in), its
        member (n,) int64, all 0, and its target (n, obs_dim), the normalized delta."""
        x = self._input(states, self.actions.encode(actions))
        return x, torch.zeros(len(x), dtype=torch.int64), self._targets(states, next_states)

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Mean squared error on normalized deltas."""
        predicted = self._normalized_deltas(states, self.actions.encode(actions))
        return torch.mean((predicted - self._targets(states, next_states)) ** 2)


TransitionModel = PerActionTransitionModel | ConditionedTransitionModel
"""Either kind: what the agent trains and :func:`survive.models.snapshot.snapshot` copies for planning."""
