"""Choosing the least dangerous action through the models (paper Algorithm 1, inner loop).

Two planners share one rule, "take the action whose predicted future is least dangerous":
- greedy: the danger of each action's predicted next state (the paper's one-step rule);
- shooting: random action sequences rolled out through the transition models, each scored by the
  worst danger along it; the first action of the safest sequence is taken. Seeing a failure coming
  several steps ahead is what makes the agent reliable (measured in benchmarks/results/tuning.json).

Scores are compared as danger logits: the sigmoid is monotonic, so the choice is the same, and the
logits stay distinguishable where the sigmoid saturates.
"""

from __future__ import annotations

import numpy as np

from survive.models.snapshot import ModelSnapshot

TIE_TOLERANCE = 1e-6
"""Scores this close to the best count as ties, broken at random (float noise is no preference)."""


def greedy_scores(models: ModelSnapshot, states: np.ndarray) -> np.ndarray:
    """Danger logit of each action's predicted next state: (batch, obs_dim) -> (batch, n_actions)."""
    next_states = models.next_states_all(states)  # (n_actions, batch, obs_dim)
    n_actions, batch, obs_dim = next_states.shape
    return models.danger_logits(next_states.reshape(-1, obs_dim)).reshape(n_actions, batch).T


def sequence_scores(models: ModelSnapshot, states: np.ndarray, sequences: np.ndarray) -> np.ndarray:
    """Worst danger logit along each action sequence from each state.

    states: (batch, obs_dim); sequences: (n_sequences, horizon) int -> (batch, n_sequences).
    """
    batch, (n_sequences, horizon) = len(states), sequences.shape
    # row b * n_sequences + k follows sequence k from state b
    visited = models.rollout(np.repeat(states, n_sequences, axis=0), np.tile(sequences, (batch, 1)))
    logits = models.danger_logits(visited.reshape(-1, states.shape[1]))
    return logits.reshape(horizon, batch, n_sequences).max(axis=0)


def pick_least(scores: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Row-wise argmin with ties broken uniformly at random: (batch, n) -> (batch,) int64."""
    ties = scores <= scores.min(axis=1, keepdims=True) + TIE_TOLERANCE
    noise = np.where(ties, rng.random(scores.shape), -1.0)
    return noise.argmax(axis=1)


def least_dangerous_actions(
    models: ModelSnapshot,
    states: np.ndarray,
    planner: str,
    plan_horizon: int,
    plan_sequences: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """The planner's action for each state: (batch, obs_dim) float32 -> (batch,) int64."""
    if planner == "greedy":
        return pick_least(greedy_scores(models, states), rng)
    n_actions = models.n_actions
    sequences = rng.integers(n_actions, size=(plan_sequences, plan_horizon))
    # every first action is tried at least once, so no action is ruled out by sampling alone
    sequences[:n_actions, 0] = np.arange(min(n_actions, plan_sequences))
    return sequences[pick_least(sequence_scores(models, states, sequences), rng), 0]
