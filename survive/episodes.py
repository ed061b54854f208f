"""Episodes as the agent learns from them: the one in progress in ``learn``, and one another controller played."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from survive.config import SurviveConfig
from survive.envs import flatten_observations


@dataclass
class Episode:
    """The episode in progress in ``learn``: its states so far, (obs_dim,) float32 each from the reset's on
    (from the last failure event's, with ``failure_event``), the planner's last plan, which warm-starts the
    next decision, and the info of its last step (or of its reset), which a failure event compares with;
    ``cut``: its first state ended the stretch before a failure event and was labelled there."""

    states: list[np.ndarray] = field(default_factory=list)
    plan: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
    cut: bool = False


def check_observed_episode(
    config: SurviveConfig,
    obs_shape: tuple[int, ...],
    observations: Any,
    actions: Any,
    terminated: bool,
    truncated: bool,
    rewards: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An episode given to ``observe_episode``, as the agent stores it: states (T + 1, obs_dim) float32,
    actions (T, ...) as given, every step's reward (T,) float64 (zeros when none are given); or a
    ValueError that says what a finished episode must hold for an agent of ``config``."""
    if config.failure_event is not None:
        raise ValueError(
            f"observe_episode: failure_event={config.failure_event!r} is judged on every step's info, "
            "and an observed episode brings only its last step's; learn from it with failure_event=None"
        )
    states = flatten_observations(np.asarray(observations), obs_shape, "observe_episode")[0]
    actions = np.asarray(actions)
    if len(states) != len(actions) + 1 or len(actions) < 1:
        raise ValueError(
            f"observe_episode: an episode of T >= 1 steps has T + 1 observations and T actions, got "
            f"{len(states)} observations and {len(actions)} actions"
        )
    if not (terminated or truncated):
        raise ValueError("observe_episode: a finished episode ends terminated or truncated; got neither")
    if rewards is None and config.objective == "reward":
        raise ValueError("observe_episode: objective='reward' learns from every step's reward; pass rewards=(T,)")
    step_rewards = np.zeros(len(actions)) if rewards is None else np.asarray(rewards, dtype=np.float64)
    if step_rewards.shape != (len(actions),) or not np.isfinite(step_rewards).all():
        raise ValueError(
            f"observe_episode: rewards must be {len(actions)} finite numbers, one per step, got {step_rewards!r}"
        )
    return states, actions, step_rewards
