"""Transition models: predict s_t+1 from s_t for every candidate action at once.

Two kinds share one contract (``fit_normalizers``, ``predict_all``, ``predict_members``, ``forward``,
``loss``):

- :class:`PerActionTransitionModel`: the paper's P^1..N, one network per discrete action (stacked).
- :class:`ConditionedTransitionModel`: one network f(s, a) with the action as an input, for continuous
  and multi-dimensional actions (and, as an option, discrete ones, one-hot), so that its cost does not
  grow with the number of actions and every transition teaches it about every action.

Either can be an ensemble (``transition_ensemble``, PETS's and MBPO's 5-7 members): ``ensemble``
independently initialized copies, stacked with the per-action networks in one batched layer (member
``e * n_networks + network``), each trained on minibatches of its own. ``predict_all`` and ``forward``
give the members' mean; ``predict_members`` every member's prediction, where they disagree on a state
the data has not covered (the planner reads that: :class:`survive.models.snapshot.EnsembleSnapshot`).
"""

from __future__ import annotations

import copy
from typing import Self

import numpy as np
import torch
from torch import nn

from survive.actions import Actions
from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class _DeltaModel(nn.Module):
    """What both kinds share: following mbrl-lib, the networks see normalized states and predict
    normalized deltas (s_t+1 - s_t), which keeps targets of every dimension on one scale; ``ensemble``
    copies of them (see the module's docstring)."""

    n_candidates: int

    def __init__(self, obs_dim: int, ensemble: int) -> None:
        super().__init__()
        if ensemble < 1:
            raise ValueError(f"ensemble must be an integer >= 1, got {ensemble!r}")
        self.ensemble = ensemble
        self.state_normalizer = Normalizer(obs_dim)
        self.delta_normalizer = Normalizer(obs_dim)

    def _member_deltas(self, states: torch.Tensor) -> torch.Tensor:
        """Every member's normalized delta under every candidate: (batch, obs_dim) -> (ensemble,
        n_candidates, batch, obs_dim)."""
        raise NotImplementedError

    def predict_members(self, states: torch.Tensor) -> torch.Tensor:
        """Every member's next state under every candidate action: (batch, obs_dim) -> (ensemble,
        n_candidates, batch, obs_dim)."""
        return states + self.delta_normalizer.denormalize(self._member_deltas(states))

    def predict_all(self, states: torch.Tensor) -> torch.Tensor:
        """Next state under every candidate action, the members' mean: (batch, obs_dim) -> (n_candidates,
        batch, obs_dim)."""
        # the denormalization is affine, so the mean of the deltas is the delta of the mean
        return states + self.delta_normalizer.denormalize(self._member_deltas(states).mean(dim=0))

    @property
    def mlp(self) -> StackedMLP:
        raise NotImplementedError

    def member(self, index: int) -> Self:
        """Ensemble member ``index`` alone, as a copy without an ensemble (the same normalizers)."""
        if not 0 <= index < self.ensemble:
            raise IndexError(f"ensemble member {index} of {self.ensemble}")
        alone = copy.deepcopy(self)
        alone.ensemble = 1
        per_member = len(self.mlp.weights[0]) // self.ensemble
        rows = slice(index * per_member, (index + 1) * per_member)
        with torch.no_grad():
            for params in (alone.mlp.weights, alone.mlp.biases):
                for i, p in enumerate(params):
                    params[i] = nn.Parameter(p[rows].clone())
        return alone

    def row_members(self, rows: int) -> torch.Tensor:
        """The ensemble member that learns from each of ``rows`` drawn transitions: (rows,) int64, every
        ensemble-th row to the same member, so that a minibatch of ensemble * batch rows gives each member
        a minibatch of its own (all 0 without an ensemble)."""
        return torch.arange(rows) % self.ensemble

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

    def __init__(
        self, obs_dim: int, n_actions: int, hidden: tuple[int, ...], generator: torch.Generator, ensemble: int = 1
    ) -> None:
        super().__init__(obs_dim, ensemble)
        self.n_candidates = n_actions
        self.networks = StackedMLP(ensemble * n_actions, obs_dim, obs_dim, hidden, generator)

    def _member_deltas(self, states: torch.Tensor) -> torch.Tensor:
        x = self.state_normalizer.normalize(states)
        deltas = self.networks(x.unsqueeze(0).expand(self.ensemble * self.n_candidates, -1, -1))
        return deltas.reshape(self.ensemble, self.n_candidates, len(states), -1)

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Next state under the given actions: (batch, obs_dim), (batch,) int64 -> (batch, obs_dim)."""
        return self.predict_all(states)[actions, torch.arange(len(states))]

    @property
    def mlp(self) -> StackedMLP:
        """The networks trained, one member per action (per ensemble member and action: e * n_actions + a)."""
        return self.networks

    def training_rows(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the loss compares, row by row: the network's input (n, obs_dim), the member that predicts
        it (n,) int64 (the taken action's network, of the row's ensemble member) and its target (n,
        obs_dim), the normalized delta."""
        members = self.row_members(len(states)) * self.n_candidates + actions
        return self.state_normalizer.normalize(states), members, self._targets(states, next_states)

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Mean squared error of each taken action's network (of the row's member) on normalized deltas."""
        rows = torch.arange(len(states))
        predicted = self._member_deltas(states)[self.row_members(len(states)), actions, rows]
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

    def __init__(
        self, obs_dim: int, actions: Actions, hidden: tuple[int, ...], generator: torch.Generator, ensemble: int = 1
    ) -> None:
        super().__init__(obs_dim, ensemble)
        self.actions = actions
        self.n_candidates = actions.n_candidates
        self.network = StackedMLP(ensemble, obs_dim + actions.input_dim, obs_dim, hidden, generator)
        # a constant of the action space, not learned: left out of the state dict
        self.register_buffer(
            "candidates", torch.from_numpy(np.ascontiguousarray(actions.candidate_inputs())), persistent=False
        )

    def _input(self, states: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        """The network's input, [normalized s, the actions' inputs]: (n, obs_dim + input_dim)."""
        return torch.cat([self.state_normalizer.normalize(states), inputs], dim=1)

    def _every_member(self, states: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        """Every member's normalized delta on every row: (n, obs_dim), (n, input_dim) -> (ensemble, n, obs_dim)."""
        return self.network(self._input(states, inputs).unsqueeze(0).expand(self.ensemble, -1, -1))

    def _member_deltas(self, states: torch.Tensor) -> torch.Tensor:
        k, batch = len(self.candidates), len(states)
        inputs = self.candidates.repeat_interleave(batch, dim=0)  # candidate-major rows
        return self._every_member(states.repeat(k, 1), inputs).reshape(self.ensemble, k, batch, -1)

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Next state under the given internal actions, the members' mean: (batch, obs_dim), (batch,
        *action_shape) -> (batch, obs_dim)."""
        deltas = self._every_member(states, self.actions.encode(actions)).mean(dim=0)
        return states + self.delta_normalizer.denormalize(deltas)

    @property
    def mlp(self) -> StackedMLP:
        """The network trained, one member (one per ensemble member)."""
        return self.network

    def training_rows(
        self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the loss compares, row by row: the network's input [normalized s, encoded a] (n, in), its
        member (n,) int64 (the row's ensemble member; all 0 without an ensemble), and its target (n,
        obs_dim), the normalized delta."""
        x = self._input(states, self.actions.encode(actions))
        return x, self.row_members(len(x)), self._targets(states, next_states)

    def loss(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor) -> torch.Tensor:
        """Mean squared error on normalized deltas, each row through its ensemble member."""
        rows = torch.arange(len(states))
        predicted = self._every_member(states, self.actions.encode(actions))[self.row_members(len(states)), rows]
        return torch.mean((predicted - self._targets(states, next_states)) ** 2)


TransitionModel = PerActionTransitionModel | ConditionedTransitionModel
"""Either kind: what the agent trains and :func:`survive.models.snapshot.snapshot` copies for planning."""
