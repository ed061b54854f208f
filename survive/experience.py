"""What the agent remembers, and what an ended stretch of play teaches it: Algorithm 1's second half.

Every step's transition goes to the replay buffer (M <- M + <s_t, a_t, s_t+1>). When an episode ends, or
(``failure_event``) a failure that play goes on after cuts it, the stretch of states since its start is
labelled by the paper's Eq. 7 (the last H_r states of a failure gamma^(T-t), the states long before it
0) and remembered for the danger map; the models then train on minibatches drawn from these memories,
which :class:`survive.buffers.Memories` hands them as samplers (:class:`survive.models.batches.TrainingData`).

Which ends are failures is the config's ``failure`` (judged on an episode's last step) and
``failure_event`` (judged on every other step): :mod:`survive.failure`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from survive.actions import Actions
from survive.buffers import ChoiceMemory, DangerMemory, Memories, ReplayBuffer
from survive.config import SurviveConfig
from survive.episodes import Episode
from survive.failure import EpisodeEnd, failure_event_predicate, failure_predicate
from survive.labels import danger_labels
from survive.models.batches import (
    ENDED_SAFELY,
    FAILED,
    GOES_ON,
)


class Stretch(NamedTuple):
    """States s_0..s_T to learn from, each (obs_dim,) float32: an ended episode's, or the states before a
    failure event. ``skip_first``: s_0 ended the stretch before (a failure event) and keeps the label it got
    there; ``ends_episode``: an episode ended here (a failure event's stretch does not end one)."""

    states: list[np.ndarray]
    failed: bool
    terminated: bool
    skip_first: bool = False
    ends_episode: bool = True

    @property
    def steps(self) -> int:
        return len(self.states) - 1


class Experience:
    """The replay buffer, the danger memory and (``amortized``) the planner's decisions of one agent, and
    the config's judgement of which ends are failures.

    Args:
        config: memory sizes, H_r, gamma, ``failure``, ``failure_event``, ``keep_danger_memory``.
        obs_dim: state dimension.
        actions: the agent's action set (its internal actions are stored).
        rewards: keep every transition's reward (for a reward model).
        outcomes: keep what followed every transition (for the survival value).
    """

    def __init__(self, config: SurviveConfig, obs_dim: int, actions: Actions, rewards: bool, outcomes: bool) -> None:
        c = self.config = config
        self.replay = ReplayBuffer(c.buffer_size, obs_dim, actions.shape, actions.dtype, rewards, outcomes=outcomes)
        self.danger_memory = DangerMemory(c.danger_memory_size, obs_dim)
        self.choices = ChoiceMemory(c.amortized_memory_size, obs_dim) if c.amortized else None
        self.memories = Memories(self.replay, self.danger_memory, self.choices)  # what the models train on
        self.is_failure = failure_predicate(c.failure)
        self.is_failure_event = failure_event_predicate(c.failure_event)

    def record(self, episode: Episode, action: Any, next_state: np.ndarray, end: EpisodeEnd) -> Stretch | None:
        """One step of ``episode``: its transition stored, ``next_state`` appended; the stretch to learn from
        when the step ended the episode, or when it was a failure event (the episode then goes on from
        ``next_state``, which that stretch labels); else None."""
        self.replay.add(episode.states[-1], action, next_state, end.reward)
        episode.states.append(next_state)
        if end.terminated or end.truncated:
            return self.stretch(episode.states, end, episode.cut)
        before, episode.info = episode.info, end.info
        if self.is_failure_event is None or not self.is_failure_event(before, end.reward, end.info):
            return None
        stretch = Stretch(episode.states, failed=True, terminated=False, skip_first=episode.cut, ends_episode=False)
        episode.states, episode.cut = episode.states[-1:], True
        return stretch

    def observed(self, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, end: EpisodeEnd) -> Stretch:
        """An episode another controller played: states (T + 1, obs_dim), internal actions (T, ...), rewards
        (T,); its transitions stored, and its stretch to learn from."""
        for t in range(len(actions)):
            self.replay.add(states[t], actions[t], states[t + 1], float(rewards[t]))
        return self.stretch(list(states), end)

    def stretch(self, states: list[np.ndarray], end: EpisodeEnd, skip_first: bool = False) -> Stretch:
        """An ended episode's states as a stretch, failed where the config's ``failure`` says so."""
        return Stretch(states, bool(self.is_failure(end)), bool(end.terminated), skip_first)

    def remember(self, stretch: Stretch) -> None:
        """Label the stretch's states (Eq. 7), remember them for the danger map, and mark how the replay's
        last transition ended (what the survival value bootstraps from)."""
        c = self.config
        horizon = c.reverse_horizon
        if stretch.failed and c.reverse_horizon_share is not None:  # H_r no longer than a share of it
            horizon = min(horizon, math.ceil(c.reverse_horizon_share * stretch.steps))
        labels, known = danger_labels(len(stretch.states), stretch.failed, horizon, c.gamma, stretch.terminated)
        known[0] &= not stretch.skip_first
        if stretch.failed and not c.keep_danger_memory:
            self.danger_memory.clear()  # the paper's μ: only the last failed episode
        self.danger_memory.add(np.stack(stretch.states), labels, known)
        if self.replay.has_outcomes:
            self.replay.mark_end(FAILED if stretch.failed else ENDED_SAFELY if stretch.terminated else GOES_ON)
