"""The minibatches the models train on, and what followed a transition: the vocabulary the memories
(:mod:`survive.buffers`) and the models (:mod:`survive.models.world`) share, kept below both."""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
import torch

GOES_ON, FAILED, ENDED_SAFELY = 0, 1, 2
"""What a transition's s' was: a state the episode went on from (or was truncated at), a failure, or a
termination that is no failure (a landing)."""


class TransitionBatch(NamedTuple):
    """A minibatch of transitions <s, a, s'>: states (batch, obs_dim) float32, actions (batch,) int64 or
    (batch, d) float32 (the agent's internal actions), next_states (batch, obs_dim) float32."""

    states: torch.Tensor
    actions: torch.Tensor
    next_states: torch.Tensor


class DangerBatch(NamedTuple):
    """A minibatch of labelled states: states (batch, obs_dim) float32, labels (batch,) float32 in [0, 1]."""

    states: torch.Tensor
    labels: torch.Tensor


class RewardBatch(NamedTuple):
    """A minibatch of transitions with the reward each paid: TransitionBatch's fields, rewards (batch,) float32."""

    states: torch.Tensor
    actions: torch.Tensor
    next_states: torch.Tensor
    rewards: torch.Tensor


class OutcomeBatch(NamedTuple):
    """A minibatch for the survival value: states and next_states (batch, obs_dim) float32, outcomes
    (batch,) int64 (:data:`GOES_ON`, :data:`FAILED` or :data:`ENDED_SAFELY`: what followed s')."""

    states: torch.Tensor
    next_states: torch.Tensor
    outcomes: torch.Tensor


class TrainingData(Protocol):
    """Where one training draws its minibatches from: the agent's memories, as samplers
    (:class:`survive.experience.Experience` provides them), so that the models stand below the memories
    that feed them. Every sampler draws uniformly with replacement, from ``generator``."""

    def replay_column(self, name: str) -> np.ndarray:
        """Every stored transition's ``name``: 'states' or 'next_states' (n, obs_dim), 'rewards' (n,)."""
        ...

    def transitions(self, batch_size: int, generator: torch.Generator) -> TransitionBatch:
        """Transitions <s, a, s'> from the replay buffer."""
        ...

    def rewarded(self, batch_size: int, generator: torch.Generator) -> RewardBatch:
        """Transitions and the reward each paid (a replay buffer that keeps rewards)."""
        ...

    @property
    def labelled_ready(self) -> bool:
        """Whether :meth:`labelled` can draw: a dangerous and a safe state are remembered."""
        ...

    def labelled(self, batch_size: int, generator: torch.Generator) -> DangerBatch:
        """Labelled states for the danger map, half dangerous and half safe."""
        ...

    def outcomes(self, batch_size: int, failure_share: float, generator: torch.Generator) -> OutcomeBatch:
        """Transitions and what followed them, for the survival value: a share drawn from those into a failure."""
        ...

    def decision_states(self) -> np.ndarray:
        """The states of the planner's remembered decisions (n, obs_dim); (0, obs_dim) without any."""
        ...

    def decisions(self, batch_size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """The planner's decisions: states (batch, obs_dim), the candidate chosen (batch,) int64."""
        ...
