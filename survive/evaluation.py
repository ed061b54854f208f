"""Greedy evaluation of an agent on seeded envs of its own (the same protocol everywhere in survive).

Episode i starts from ``reset(seed=seed + i)``, whether the episodes are played one after another in
one env or all at once, one env each, through one ``predict`` call per step for the whole batch. For
Survive the two give the same returns (a batch draws as one-by-one calls do, see ``Survive.predict``;
BLAS may round a batch's products differently in the last bit, which could only flip a near-tie: it has
not in any check here), and the batch is faster, since much of a decision's cost is per call.

An evaluation asked only whether it reaches a threshold (:func:`evaluate_until_decided`) stops as soon as
it cannot: when the best mean still possible (the finished episodes' returns, plus for each other one its
return so far and the most it can still earn before its time limit, at :func:`step_reward_bound` a step)
falls below the threshold. Its verdict is the full evaluation's; only the mean it reports is then that
bound, an upper bound on the mean the full evaluation would have measured.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from survive.failure import EpisodeEnd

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
    return _play(agent, env, n_episodes, seed, pass_state, progress, None).returns


@dataclass(frozen=True)
class Episodes:
    """What :func:`evaluate_episodes` played: (n_episodes,) each episode's return, its steps, and whether
    it failed by the failure predicate (a time limit's cut never is one)."""

    returns: np.ndarray
    lengths: np.ndarray
    failed: np.ndarray


def evaluate_episodes(
    agent: Any,
    env: str | gym.Env | Sequence[gym.Env],
    n_episodes: int,
    seed: int | None = None,
    pass_state: bool = True,
    progress: bool = False,
    failure: str | None = None,
) -> Episodes:
    """:func:`evaluate`, with each episode's length and whether it failed: the crash rate the games report.

    failure: a :mod:`survive.failure` name ('terminated', 'info:crashed', ...) judged on each episode's
    last step; None takes the agent's own (``agent.config.failure``), or 'terminated' for an agent
    without one (an SB3 model).
    """
    from survive.failure import failure_predicate

    name = failure if failure is not None else getattr(getattr(agent, "config", None), "failure", "terminated")
    tally = _Tally(n_episodes, failure=failure_predicate(name))
    _play(agent, env, n_episodes, seed, pass_state, progress, tally)
    return Episodes(tally.returns, tally.steps, tally.failed)


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate_until_decided` found.

    returns: (n_episodes,) each episode's return, so far where it was stopped (or never started: 0).
    finished: (n_episodes,) bool, the episodes played to their end.
    best_mean: the mean return where every episode finished; else the best mean still possible when the
        evaluation stopped (an upper bound on the full evaluation's mean, below ``threshold``).
    threshold: the mean return the evaluation was asked to reach.
    """

    returns: np.ndarray
    finished: np.ndarray
    best_mean: float
    threshold: float

    @property
    def decided_early(self) -> bool:
        """Whether it stopped before every episode ended (it could no longer reach the threshold)."""
        return not bool(self.finished.all())

    @property
    def passed(self) -> bool:
        """Whether the mean return reached the threshold: the full evaluation's verdict."""
        return not self.decided_early and self.best_mean >= self.threshold

    @property
    def std(self) -> float:
        """The returns' standard deviation, NaN where the evaluation stopped early."""
        return float("nan") if self.decided_early else float(self.returns.std())


def evaluate_until_decided(
    agent: Any,
    env: str | gym.Env | Sequence[gym.Env],
    n_episodes: int,
    threshold: float | None,
    seed: int | None = None,
    pass_state: bool = True,
    step_reward: float | None = None,
    progress: bool = False,
) -> Evaluation:
    """:func:`evaluate`, asked only whether the mean return reaches ``threshold``: it stops as soon as the
    best mean still possible falls below it (the module docstring says how that is bounded), and plays
    every episode otherwise. The verdict (:attr:`Evaluation.passed`) is always the full evaluation's.
    ``threshold=None`` plays every episode (an :class:`Evaluation` of a full evaluation).

    step_reward: the most one step can earn; None looks it up for the env (:func:`step_reward_bound`) and
        raises ``ValueError`` for an env whose bound is not known. An env without a time limit is
        played in full (what an unfinished episode can still earn is unbounded).
    """
    if threshold is None:
        tally = _play(agent, env, n_episodes, seed, pass_state, progress, None)
        return Evaluation(tally.returns, tally.finished, tally.best_mean(), -np.inf)
    step_reward = step_reward_of(env, threshold) if step_reward is None else step_reward
    limits = [None if spec is None else spec.max_episode_steps for spec in _specs_of(env)]
    known = [steps for steps in limits if steps is not None]
    limit = max(known) if known and len(known) == len(limits) else None  # the longest episode any env allows
    tally = _Tally(n_episodes, threshold, float(step_reward), limit)
    _play(agent, env, n_episodes, seed, pass_state, progress, tally)
    return Evaluation(tally.returns, tally.finished, tally.best_mean(), float(threshold))


def step_reward_bound(spec: gym.envs.registration.EnvSpec | None) -> float | None:
    """The most one step of the env can earn, for the envs whose reward is bounded by construction
    (CartPole and the :mod:`survive.suite` variants: 1; InvertedPendulum: 1; InvertedDoublePendulum: its
    ``healthy_reward``, 10 by default, less its penalties); None where it is not known, and for an env
    wrapped in more than ``gymnasium.make`` adds (a reward wrapper would change the bound)."""
    if spec is None or not isinstance(spec.entry_point, str) or spec.additional_wrappers:
        return None
    name = spec.entry_point.rpartition(":")[2]
    if name in ("CartPoleEnv", "cartpole", "InvertedPendulumEnv"):
        return 1.0
    if name == "InvertedDoublePendulumEnv":
        return float(spec.kwargs.get("healthy_reward", 10.0))
    return None


def step_reward_of(env: str | gym.Env | Sequence[gym.Env], threshold: float) -> float:
    """:func:`step_reward_bound` for the env(s) an evaluation plays (the largest over a list of envs), or a
    ``ValueError`` that says what to pass."""
    specs = _specs_of(env)
    bounds = [step_reward_bound(spec) for spec in specs]
    if not bounds or None in bounds:
        unknown = next((spec for spec, bound in zip(specs, bounds) if bound is None), None)
        name = unknown.id if unknown is not None else "this env"
        raise ValueError(
            f"the most one step of {name} can earn is not known (or it is wrapped), so an evaluation cannot tell "
            f"early that it will miss {threshold:g}: pass step_reward (the largest reward of one step), or "
            "evaluate in full"
        )
    return max(bound for bound in bounds if bound is not None)


def make_eval_envs(env_id: str, n_episodes: int, kwargs: dict[str, Any] | None = None) -> list[gym.Env]:
    """n_episodes fresh copies of ``env_id`` (made with ``kwargs``), for a batched evaluation (any algorithm's:
    no space checks)."""
    from survive.envs import cannot_make

    try:
        return [gym.make(env_id, **(kwargs or {})) for _ in range(n_episodes)]
    except gym.error.Error as error:
        raise ValueError(cannot_make(env_id, error)) from error


class _Tally:
    """Each episode's return and steps so far, and whether the threshold is still within reach.

    With ``step_reward`` r and a time limit L, an episode at return G after t steps can end at most at
    G + max(r, 0) (L - t) (it may also end at once: where every step costs, ending soonest earns most),
    an episode not yet started at max(r, 0) L, a finished one at its return.
    """

    def __init__(
        self,
        n: int,
        threshold: float = -np.inf,
        step_reward: float = np.inf,
        limit: int | None = None,
        failure: Callable[[Any], bool] | None = None,
    ):
        self.returns, self.steps = np.zeros(n), np.zeros(n, np.int64)
        self.finished, self.failed = np.zeros(n, bool), np.zeros(n, bool)
        self.threshold, self.step_reward, self.limit = threshold, step_reward, limit
        self.failure = failure  # judges each episode's last step (survive.failure.EpisodeEnd)

    def step(self, episode: int, reward: float, ended: bool, end: EpisodeEnd | None = None) -> None:
        """One step's reward; ``end``: the step as env.step returned it where it ended the episode, judged
        by the failure predicate (None: not judged)."""
        self.returns[episode] += float(reward)
        self.steps[episode] += 1
        self.finished[episode] = ended
        if end is not None and self.failure is not None:
            self.failed[episode] = self.failure(end)

    def best_mean(self) -> float:
        if self.finished.all():
            return float(self.returns.mean())
        if self.limit is None:
            return float("inf")
        still = np.where(self.finished, 0.0, max(self.step_reward, 0.0) * np.maximum(self.limit - self.steps, 0))
        return float((self.returns + still).mean())

    def decided(self) -> bool:
        """Whether the threshold is out of reach (by more than rounding: the verdict must stay the full one's)."""
        if self.threshold == -np.inf:  # a full evaluation
            return False
        return self.best_mean() < self.threshold - 1e-9 * max(1.0, abs(self.threshold))


def _play(
    agent: Any,
    env: str | gym.Env | Sequence[gym.Env],
    n_episodes: int,
    seed: int | None,
    pass_state: bool,
    progress: bool,
    tally: _Tally | None,
) -> _Tally:
    """Play the evaluation into ``tally`` (a fresh one if None: played in full)."""
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    tally = tally or _Tally(n_episodes)
    if isinstance(env, gym.Env):
        with _bar(progress, n_episodes) as bar:
            for episode in range(n_episodes):
                if not _play_one(agent, env, _seed(seed, episode), pass_state, episode, tally):
                    break
                bar.update()
            return tally
    if isinstance(env, str):
        made = make_eval_envs(env, n_episodes)
        try:
            return _play(agent, made, n_episodes, seed, pass_state, progress, tally)
        finally:
            for copy in made:
                copy.close()
    envs = list(env)
    if len(envs) != n_episodes:
        raise ValueError(f"a batched evaluation plays one episode per env: got {len(envs)} envs for {n_episodes}")
    with _bar(progress, n_episodes) as bar:
        _play_batch(agent, envs, seed, pass_state, bar.update, tally)
    return tally


def _play_one(agent: Any, env: gym.Env, seed: int | None, pass_state: bool, episode: int, tally: _Tally) -> bool:
    """One episode, one observation per ``predict`` call (any agent with SB3's predict can play it);
    False where the evaluation was decided before it ended."""
    obs, _ = env.reset(seed=seed)
    done, state = False, None
    while not done:
        if pass_state:
            action, state = agent.predict(obs, state=state, deterministic=True)
        else:
            action, _ = agent.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        done = bool(terminated or truncated)
        end = EpisodeEnd(obs, float(reward), bool(terminated), bool(truncated), info) if done else None
        tally.step(episode, float(reward), done, end)
        if tally.decided():
            return False
    return True


def _play_batch(
    agent: Any, envs: list[gym.Env], seed: int | None, pass_state: bool, done: Callable[[int], Any], tally: _Tally
) -> None:
    """One episode in each env, stepped together; ``done(k)`` as k more end; stops once ``tally`` is decided."""
    observations = [env.reset(seed=_seed(seed, i))[0] for i, env in enumerate(envs)]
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
            observations[i], reward, terminated, truncated, info = envs[i].step(actions[row])
            ended = bool(terminated or truncated)
            end = EpisodeEnd(observations[i], float(reward), bool(terminated), bool(truncated), info) if ended else None
            tally.step(i, float(reward), ended, end)
            if not ended:
                going_on.append(row)
        if len(going_on) < len(running):
            done(len(running) - len(going_on))
        if tally.decided():
            return
        running = [running[row] for row in going_on]
        if state is not None:  # only ever set when passed back (SB3's feed-forward policies return None)
            state = _rows(state, going_on)


def _specs_of(env: str | gym.Env | Sequence[gym.Env]) -> list[gym.envs.registration.EnvSpec | None]:
    """The specs of the envs an evaluation plays (their time limits and reward bounds), one per env."""
    if isinstance(env, str):
        from survive.envs import env_spec

        return [env_spec(env)]
    return [copy.spec for copy in ([env] if isinstance(env, gym.Env) else list(env))]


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
