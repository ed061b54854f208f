"""What the planners need of the models: the :class:`WorldModel` protocol, and the one step every rule takes.

:mod:`survive.models.snapshot` provides it from the learned networks; tests provide toy worlds, and a
simulator can too. Everything else in :mod:`survive.planning` stands on this module.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Rewards(Protocol):
    """What the reward objective needs of a reward model (:class:`survive.models.snapshot.RewardSnapshot`)."""

    def action_inputs(self, actions: np.ndarray) -> np.ndarray:
        """Candidate indices (...) int, or internal box actions (..., d) float -> model inputs (..., input_dim)."""
        ...

    def rewards(self, states: np.ndarray, inputs: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """(n, obs_dim), (n, input_dim) model inputs, (n, obs_dim) -> (n,) predicted rewards."""
        ...


class WorldModel(Protocol):
    """The world as the planner sees it: where each action leads, how dangerous a state is, and (where
    learned) the survival value, the amortized policy and the reward (:mod:`survive.models.snapshot`)."""

    n_candidates: int
    """How many candidate actions the one-step rule chooses among (every action of a discrete space)."""

    @property
    def candidates(self) -> np.ndarray | None:
        """(n_candidates, input_dim) float32: the candidate actions as model inputs, for box actions the
        internal actions themselves (box planners need them); None for models with one network per action."""
        ...

    @property
    def reward(self) -> Rewards | None:
        """The reward model (:class:`survive.planning.scores.SafeReturn` needs it); None without one."""
        ...

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (n_candidates, batch, obs_dim): the next state under every candidate action."""
        ...

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(batch, obs_dim), (batch, horizon) int candidate indices, or (batch, horizon, d) float internal
        actions for a continuous space -> (horizon, batch, obs_dim): the states visited."""
        ...

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (batch,) pre-sigmoid danger."""
        ...

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch,) the survival value's pre-sigmoid V(s), or None without a value:
        scored at the state a plan ends in, it stands for the failures beyond the plan's horizon."""
        ...

    def policy_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch, n_candidates) the amortized policy's logits, or None without one
        (:mod:`survive.models.amortized`; planners never call it, ``predict`` does)."""
        ...


def box_candidates(models: WorldModel) -> np.ndarray:
    """The candidate actions as internal box actions: (n_candidates, d) float32."""
    if models.candidates is None:
        raise ValueError("planning over box actions needs action-conditioned models (their candidate actions)")
    return models.candidates


def one_step(models: WorldModel, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate action's predicted next state and its danger logit: (batch, obs_dim) ->
    (n_candidates, batch, obs_dim), (n_candidates, batch). The paper's rule takes the argmin over them."""
    next_states = models.next_states_all(states)
    n_actions, batch, obs_dim = next_states.shape
    return next_states, models.danger_logits(next_states.reshape(-1, obs_dim)).reshape(n_actions, batch)
