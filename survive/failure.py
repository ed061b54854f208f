"""What counts as a failure: named predicates, saved with an agent as their name (data, not code).

Survive learns its danger map from the states just before a failure. Gymnasium's ``terminated`` is
often exactly that (CartPole's pole falls, Hopper falls over), but not always: LunarLander-v3 also
terminates when it lands, Acrobot-v1 and MountainCar-v0 terminate when they reach the goal. A failure
predicate says which episode ends are failures. It is judged on the step that ends an episode
(terminated or truncated) and sees that step's observation, reward, flags and info.

Names accepted by :class:`survive.SurviveConfig`'s ``failure``:

- ``"terminated"`` (the default): every termination is a failure, no truncation is.
- ``"terminated_with_penalty"``: a termination whose last reward is negative (LunarLander's crash
  gives -100, its landing +100).
- ``"never"``: nothing is a failure (termination is success); Survive then has nothing to learn from,
  and says so.
- ``"info:<key>"``: a failure when the last step's ``info[key]`` is true (e.g. ``"info:crashed"`` for
  highway-env), whether the episode terminated or was truncated.

:func:`register_failure` adds a named predicate of your own; an agent saved with it needs it
registered again before loading.

A game can also fail without ending: a life lost while others remain, a point conceded while the match
goes on. ``failure_event`` (:data:`FAILURE_EVENTS`) names a predicate judged after every step that does
not end the episode; where it holds, the states since the last such cut are labelled as a failed
episode's (the reverse-horizon labels before the event), remembered and trained on, and play goes on,
as Stable-Baselines3's Atari wrappers end an episode for the learner at a life loss. The step that ends
an episode is judged by ``failure`` alone: a life lost on the step a time limit cuts leaves that
stretch's head unlabelled, as any truncation does.

Events:

- ``"life_lost"``: ``info["lives"]`` fell (ALE's lives counter; MinAtar's Gymnasium envs have none);
- ``"negative_reward"``: the step's reward is negative (Pong's point conceded);
- ``"info:<key>"``: the step's ``info[key]`` is true.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np


class EpisodeEnd(NamedTuple):
    """The step that ended an episode, as ``env.step`` returned it."""

    observation: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


FailurePredicate = Callable[[EpisodeEnd], bool]

FAILURES: dict[str, FailurePredicate] = {
    "terminated": lambda end: end.terminated,
    "terminated_with_penalty": lambda end: end.terminated and end.reward < 0,
    "never": lambda end: False,
}
"""Named failure predicates; ``info:<key>`` is handled by :func:`failure_predicate`."""

INFO_PREFIX = "info:"

TERMINATION_IS_NOT_ALWAYS_FAILURE: dict[str, str] = {
    "Acrobot": "termination is reaching the goal: survival is the wrong objective here",
    "MountainCar": "termination is reaching the goal: survival is the wrong objective here",
    "LunarLander": "landing terminates too: use failure='terminated_with_penalty'",
    "Freeway": "the episode terminates on a timer, not on a failure: survival is the wrong objective here",
    "Pong": "a game ends when either side reaches 21, won or lost: use failure='terminated_with_penalty' and "
    "failure_event='negative_reward' (a point conceded)",
}
"""Env id prefixes whose terminations include successes, and what to do about it (a warning only)."""


def _info_key(name: str, named: dict[str, Any], accepted: str) -> str | None:
    """The key of an ``info:<key>`` name, or None for a name of ``named``; else a ValueError that says
    what is ``accepted``. One reading of the names for failures and failure events alike."""
    if isinstance(name, str) and name.startswith(INFO_PREFIX) and name[len(INFO_PREFIX) :]:
        return name[len(INFO_PREFIX) :]
    if not isinstance(name, str) or name not in named:
        raise ValueError(f"{accepted}one of {', '.join(map(repr, named))} or 'info:<key>'")
    return None


def check_failure(name: str) -> None:
    """Raise a ValueError that lists the accepted names unless ``name`` is one (or ``info:<key>``)."""
    _info_key(name, FAILURES, "")


def failure_predicate(name: str) -> FailurePredicate:
    """The predicate a name stands for."""
    key = _info_key(name, FAILURES, "")
    if key is not None:
        return lambda end: bool(end.info.get(key, False))
    return FAILURES[name]


EventPredicate = Callable[[dict[str, Any], float, dict[str, Any]], bool]
"""``event(info before the step, reward, info after it) -> bool``: a failure inside the episode."""


def _lives(info: dict[str, Any]) -> float:
    if "lives" not in info:
        raise ValueError(
            "failure_event='life_lost' needs info['lives'] (ALE's lives counter), but the step's "
            f"info has keys {sorted(info)}; use 'negative_reward' or 'info:<key>' for this env"
        )
    return float(info["lives"])


FAILURE_EVENTS: dict[str, EventPredicate] = {
    # the first step after a reset that gave no info (a VecEnv's) has nothing to compare with: no event
    "life_lost": lambda before, reward, info: _lives(info) < before.get("lives", -np.inf),
    "negative_reward": lambda before, reward, info: reward < 0,
}
"""Named failure events, judged after every step that does not end the episode; ``info:<key>`` is
handled by :func:`failure_event_predicate`."""


def check_failure_event(name: str) -> None:
    """Raise a ValueError that lists the accepted names unless ``name`` is one (or ``info:<key>``)."""
    _info_key(name, FAILURE_EVENTS, "None, ")


def failure_event_predicate(name: str | None) -> EventPredicate | None:
    """The event predicate a name stands for (None for None: failures only end episodes)."""
    if name is None:
        return None
    key = _info_key(name, FAILURE_EVENTS, "None, ")
    if key is not None:
        return lambda before, reward, info: bool(info.get(key, False))
    return FAILURE_EVENTS[name]


def register_failure(name: str, predicate: FailurePredicate) -> None:
    """Add a named predicate (``predicate(EpisodeEnd) -> bool``) to :data:`FAILURES`."""
    if not name or name.startswith(INFO_PREFIX) or name in FAILURES:
        raise ValueError(f"cannot register failure {name!r}: the name is empty, taken or starts with {INFO_PREFIX!r}")
    FAILURES[name] = predicate


NO_FAILURE_EPISODES = 10
"""After this many episodes without one failure, ``learn`` says so (:func:`no_failure_warning`)."""


def no_failure_warning(episodes: int, failures: int, failure: str, failure_event: str | None) -> str | None:
    """What ``learn`` says when :data:`NO_FAILURE_EPISODES` episodes or more have ended and none failed: the
    danger map has learned nothing, and how else this env may signal a failure. None otherwise (and with
    failure='never', which is warned about already)."""
    if failures or episodes < NO_FAILURE_EPISODES or failure == "never":
        return None
    event = "" if failure_event is None else f", failure_event={failure_event!r}"
    return (
        f"{episodes} episodes ended and none failed (failure={failure!r}{event}): the danger map has nothing to "
        "learn from until one does. If this env marks failure otherwise, say how: failure='info:<key>' (judged "
        "on an episode's last step) or 'terminated_with_penalty', or, for a failure inside an episode that "
        "goes on (a life lost, a point conceded, a crash flagged in info), failure_event='life_lost', "
        "'negative_reward' or 'info:<key>' (survive.failure)"
    )


def failure_warning(env_id: str | None, failure: str) -> str | None:
    """A warning when nothing can fail (``"never"``), or when an env is known to terminate on success
    and every termination counts as failure; None when there is nothing to say."""
    if failure == "never":
        return "failure='never': no episode can fail, so the danger map has nothing to learn from"
    if env_id is None or failure != "terminated":
        return None
    for prefix, advice in TERMINATION_IS_NOT_ALWAYS_FAILURE.items():
        if env_id.split("/")[-1].startswith(prefix):
            return f"{env_id}: {advice} (see survive.failure)"
    return None
