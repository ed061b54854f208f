"""Choosing the least dangerous action through the models (paper Algorithm 1, inner loop).

Two planners share one rule, "take the action whose predicted future is least dangerous":
- greedy: the danger of each action's predicted next state (the paper's one-step rule);
- shooting: random action sequences rolled out through the transition models, each scored by the
  worst danger along it; the first action of the safest sequence is taken. Seeing a failure coming
  several steps ahead is what makes the agent reliable (measured in benchmarks/results/tuning_exploration.json).

Scores are compared as danger logits: the sigmoid is monotonic, so the choice is the same, and the
logits stay distinguishable where the sigmoid saturates.
"""

from __future__ import annotations

import numpy as np

from survive.models.snapshot import ModelSnapshot, sigmoid

TIE_TOLERANCE = 1e-6
"""Scores this close to the best count as ties, broken at random (float noise is no preference)."""


def greedy_scores(models: ModelSnapshot, states: np.ndarray) -> np.ndarray:
    """Danger logit of each action's predicted next state: (batch, obs_dim) -> (batch, n_actions)."""
    next_states = models.next_states_all(states)  # (n_actions, batch, obs_dim)
    n_actions, batch, obs_dim = next_states.shape
    return models.danger_logits(next_states.reshape(-1, obs_dim)).reshape(n_actions, batch).T


def sequence_scores(models: ModelSnapshot, states: np.ndarray, sequences: np.ndarray, score: str = "max") -> np.ndarray:
    """How dangerous each action sequence is from its state: the worst danger along it ('max', as a
    logit) or its mean danger ('mean', which accepts a brief rise in danger for a lasting fall).

    states: (batch, obs_dim); sequences: (batch, n_sequences, horizon) int -> (batch, n_sequences).
    """
    batch, n_sequences, horizon = sequences.shape
    # row b * n_sequences + k follows sequence k from state b
    visited = models.rollout(np.repeat(states, n_sequences, axis=0), sequences.reshape(-1, horizon))
    logits = models.danger_logits(visited.reshape(-1, states.shape[1])).reshape(horizon, batch, n_sequences)
    if score == "mean":
        return sigmoid(logits).mean(axis=0)
    return logits.max(axis=0)


def sample_sequences(
    rng: np.random.Generator, batch: int, n_sequences: int, horizon: int, n_actions: int, persistence: float
) -> np.ndarray:
    """Random action sequences, (batch, n_sequences, horizon) int64.

    Each action repeats the one before with probability ``persistence`` (else it is drawn uniformly),
    so sequences also contain the sustained pushes that uniform noise almost never produces.
    """
    sequences = rng.integers(n_actions, size=(batch, n_sequences, horizon))
    if persistence > 0:
        fresh = rng.random(sequences.shape) >= persistence
        fresh[..., 0] = True
        source = np.maximum.accumulate(np.where(fresh, np.arange(horizon), 0), axis=2)
        sequences = np.take_along_axis(sequences, source, axis=2)
    # every first action is tried at least once, so no action is ruled out by sampling alone
    shown = min(n_actions, n_sequences)
    sequences[:, :shown, 0] = np.arange(shown)
    return sequences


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
    persistence: float = 0.0,
    previous_plans: np.ndarray | None = None,
    score: str = "max",
) -> tuple[np.ndarray, np.ndarray | None]:
    """The planner's action for each state, and the plan it came from.

    states: (batch, obs_dim) float32; previous_plans: (batch, plan_horizon) int, the plans returned
    for the previous step, or None. A previous plan, shifted by one step, competes with the fresh
    samples (model-predictive control's warm start), so a good plan found once is not lost to sampling.
    Returns actions (batch,) int64 and plans (batch, plan_horizon) int64 (None for 'greedy').
    """
    if planner == "greedy":
        return pick_least(greedy_scores(models, states), rng), None
    batch, n_actions = len(states), models.n_actions
    sequences = sample_sequences(rng, batch, plan_sequences, plan_horizon, n_actions, persistence)
    if previous_plans is not None and plan_sequences > n_actions:
        sequences[:, -1, :-1] = previous_plans[:, 1:]
    best = pick_least(sequence_scores(models, states, sequences, score), rng)
    plans = sequences[np.arange(batch), best]
    return plans[:, 0], plans
