"""Greedy evaluation of an agent on seeded envs of its own (the same protocol everywhere in survive).

Episode i starts from ``reset(seed=seed + i)``, whether the episodes are played one after another in
one env or all at once, one env each, through one ``predict`` call per step for the whole batch. For
Survive the two give the same returns (a batch draws as one-by-one calls do, see ``Survive.predict``;
BLAS may round a batch's products differently in the last bit, which could only flip a near-tie: it has
not in any check here), and the batch is faster, since much of a decision's cost is per call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

EVAL_SEED_OFFSET = 10_000
"""Evaluation envs are seeded with the training seed plus this, so they never replay training's start states."""


def evaluate(
    agent: Any,
    env: str | gym.Env | Sequence[gym.Env],
    n_episodes: int,
    seed: int | None = None,
    pass_state: bool = True,
    progress: bool = False,
) -> np.ndarray:
    """Run n_episodes greedy episodes and return their returns, (n_episodes,) float.

    agent: anything with SB3's ``predict(obs, state=None, deterministic=True) -> (action, state)``.
    env: one env, played one episode after another; or a list of n_episodes envs (:func:`make_eval_envs`),
        one episode each, all stepped together with one ``predict`` call on the batch of their
        observations; or an env id, for n_episodes envs of it made, played batched and closed here.
        Either way used for nothing else, and episode i starts from ``reset(seed=seed + i)``
        (unseeded when seed is None).
    pass_state: True passes the state ``predict`` returned back in with the next observation, from
        None at each episode's start, as SB3's ``evaluate_policy`` does (Survive's state is its plan;
        batched, the rows of the episodes still running); False is the plain loop of SB3's README,
        ``action, _ = model.predict(obs, deterministic=True)``, which drops it.
    progress: a progress bar over finished episodes.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    if isinstance(env, gym.Env):
        with _bar(progress, n_episodes) as bar:
            returns = np.zeros(n_episodes)
            for episode in range(n_episodes):
                returns[episode] = _evaluate_one(agent, env, _seed(seed, episode), pass_state)
                bar.update()
            return returns
    if isinstance(env, str):
        made = make_eval_envs(env, n_episodes)
        try:
            return evaluate(agent, made, n_episodes, seed, pass_state, progress)
        finally:
            for copy in made:
                copy.close()
    envs = list(env)
    if len(envs) != n_episodes:
        raise ValueError(f"a batched evaluation plays one episode per env: got {len(envs)} envs for {n_episodes}")
    with _bar(progress, n_episodes) as bar:
        return _evaluate_batch(agent, envs, seed, pass_state, bar.update)


def make_eval_envs(env_id: str, n_episodes: int) -> list[gym.Env]:
    """n_episodes fresh copies of ``env_id``, for a batched evaluation (any algorithm's: no space checks)."""
    try:
        return [gym.make(env_id) for _ in range(n_episodes)]
    except gym.error.Error as error:
        raise ValueError(f"cannot make env {env_id!r}: {error}") from error


def _evaluate_one(agent: Any, env: gym.Env, seed: int | None, pass_state: bool) -> float:
    """One episode, one observation per ``predict`` call (any agent with SB3's predict can play it)."""
    obs, _ = env.reset(seed=seed)
    done, state, episode_return = False, None, 0.0
    while not done:
        if pass_state:
            action, state = agent.predict(obs, state=state, deterministic=True)
        else:
            action, _ = agent.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        episode_return += float(reward)
        done = terminated or truncated
    return episode_return


def _evaluate_batch(
    agent: Any, envs: list[gym.Env], seed: int | None, pass_state: bool, done: Callable[[int], Any]
) -> np.ndarray:
    """One episode in each env, stepped together: (len(envs),) returns; ``done(k)`` as k more end."""
    observations = [env.reset(seed=_seed(seed, i))[0] for i, env in enumerate(envs)]
    returns = np.zeros(len(envs))
    running = list(range(len(envs)))
    state = None  # SB3's recurrent state, one row per running episode; Survive's is its plans
    while running:
        batch = np.stack([observations[i] for i in running])
        if pass_state:
            actions, state = agent.predict(batch, state=state, deterministic=True)
        else:
            actions, _ = agent.predict(batch, deterministic=True)
        going_on = []
        for row, i in enumerate(running):
            observations[i], reward, terminated, truncated, _ = envs[i].step(actions[row])
            returns[i] += float(reward)
            if not (terminated or truncated):
                going_on.append(row)
        if len(going_on) < len(running):
            done(len(running) - len(going_on))
        running = [running[row] for row in going_on]
        if state is not None:  # only ever set when passed back (SB3's feed-forward policies return None)
            state = _rows(state, going_on)
    return returns


def _rows(state: Any, rows: list[int]) -> Any:
    """The state of the episodes that go on: rows of an array (Survive's plans)."""
    if isinstance(state, np.ndarray):
        return state[rows]
    raise TypeError(
        f"a batched evaluation with pass_state=True needs predict's state as one array row per observation, "
        f"got {type(state).__name__}; evaluate in one env (a single gym.Env) instead"
    )


def _seed(seed: int | None, episode: int) -> int | None:
    return None if seed is None else seed + episode


def _bar(progress: bool, total: int) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="episode", desc="Evaluating", disable=not progress, leave=False)
