"""The Survive agent (paper Algorithm 1) behind Stable-Baselines3's API."""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from survive.actions import action_set
from survive.buffers import ENDED_SAFELY, FAILED, GOES_ON, ChoiceMemory, DangerMemory, ReplayBuffer
from survive.callbacks import (
    BaseCallback,
    CallbackList,
    ProgressBarCallback,
    as_callback,
    batch_step_locals,
    step_locals,
)
from survive.config import SurviveConfig
from survive.envs import (
    ObservationError,
    check_spaces,
    env_id_of,
    flatten_observations,
    is_vec_env,
    make_learning_env,
)
from survive.episodes import Episode, check_observed_episode
from survive.failure import EpisodeEnd, failure_event_predicate, failure_predicate, failure_warning
from survive.labels import danger_labels
from survive.logger import EpisodeLogger, tensorboard_run
from survive.models.world import SurvivalModels
from survive.planning import Planner
from survive.policy import PlanningPolicy
from survive.serialization import agent_state, load_agent, load_agent_state, save_agent
from survive.threads import DEFAULT_THREADS, limit_blas, limit_threads

if TYPE_CHECKING:  # Stable-Baselines3 is an extra: its VecEnv names a type, nothing is imported at run time
    from stable_baselines3.common.vec_env import VecEnv

PLANNING_FIELDS = frozenset(f.name for f in dataclasses.fields(SurviveConfig) if f.name.startswith("plan"))
"""The config fields :meth:`Survive.set_planning` may change: how decisions are made, not what is learned."""


class Survive:
    """Model-based survival: learn where failure lies, then steer away from it.

    Args:
        env: an env id such as ``"CartPole-v1"``, a ``gymnasium.Env``, or a Stable-Baselines3 VecEnv
            (``make_vec_env("CartPole-v1", n_envs=4)``: every copy is stepped with one batched plan): Box
            observations of any shape and dtype (flattened to float32), Discrete or bounded Box actions.
            To build an agent without an env (to predict with, or to load into), use :meth:`from_spaces`.
        config: hyperparameters; ``SurviveConfig()`` when omitted.
        seed: seeds the models' initial weights, minibatches, exploration, the planner and the env's
            first reset. None draws one.
        log_dir: where ``progress.csv`` (and TensorBoard events, when installed) are written.
        verbose: 1 prints a line per episode (per ``log_interval`` episodes of :meth:`learn`).
        torch_threads: threads PyTorch and NumPy's BLAS may use in ``learn`` (both), ``predict`` and
            ``danger`` (the BLAS), restored afterwards; None leaves the libraries' own settings.
        tensorboard_log: SB3's: a folder in which each :meth:`learn` call writes its TensorBoard events
            to a run folder of its own, ``tb_log_name`` and a number (``Survive_1``, ``Survive_2``, ...;
            with ``reset_num_timesteps=False``, the last one goes on), instead of to ``log_dir``. None: the
            events go to ``log_dir``, if any.
        **overrides: config fields to change, e.g. ``Survive("CartPole-v1", reverse_horizon=15)``.

    The learned models and their optimizers are ``models`` (:class:`survive.models.world.SurvivalModels`);
    decisions are ``policy``'s (:class:`survive.policy.PlanningPolicy`).
    """

    def __init__(
        self,
        env: str | gym.Env | VecEnv,
        config: SurviveConfig | None = None,
        seed: int | None = None,
        log_dir: str | Path | None = None,
        verbose: int = 0,
        torch_threads: int | None = DEFAULT_THREADS,
        tensorboard_log: str | Path | None = None,
        **overrides: Any,
    ) -> None:
        if env is None:
            raise ValueError(
                "Survive needs an env (an id, a gymnasium.Env or an SB3 VecEnv); without one use Survive.from_spaces"
            )
        self.env: Any = make_learning_env(env)  # a gymnasium.Env or an SB3 VecEnv
        self.env_id = env if isinstance(env, str) else env_id_of(self.env)
        config = config or SurviveConfig()
        config = config.replace(**overrides) if overrides else config
        self._setup(self.env.observation_space, self.env.action_space, config, seed, log_dir, verbose, torch_threads)
        self.tensorboard_log = tensorboard_log

    @classmethod
    def from_spaces(
        cls,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: SurviveConfig | None = None,
        seed: int | None = None,
        env_id: str | None = None,
        log_dir: str | Path | None = None,
        verbose: int = 0,
        torch_threads: int | None = DEFAULT_THREADS,
        tensorboard_log: str | Path | None = None,
    ) -> Survive:
        """An agent for these spaces with no env: it predicts, and learns once given one (``set_env``)."""
        agent = cls.__new__(cls)
        agent.env, agent.env_id = None, env_id
        agent._setup(observation_space, action_space, config, seed, log_dir, verbose, torch_threads)
        agent.tensorboard_log = tensorboard_log
        return agent

    def _setup(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: SurviveConfig | None,
        seed: int | None,
        log_dir: str | Path | None,
        verbose: int,
        torch_threads: int | None,
    ) -> None:
        """Models, memories, policy and random generators, from the spaces and the config."""
        check_spaces(observation_space, action_space)
        self.observation_space, self.action_space = observation_space, action_space
        self.config = c = config or SurviveConfig()
        self.seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        self.verbose, self.torch_threads = verbose, torch_threads
        self.logger = EpisodeLogger(log_dir)
        self.log_interval: int | None = 1  # learn's: episodes between TensorBoard points and printed lines
        self.num_timesteps = self.episodes = self.failures = 0
        self.obs_shape: tuple[int, ...] = tuple(observation_space.shape or ())
        self.obs_dim = int(np.prod(self.obs_shape))
        self.actions = action_set(action_space, grid=c.plan_box_sampling == "grid")  # int index or [-1, 1]^d
        self.is_failure = failure_predicate(c.failure)
        self.is_failure_event = failure_event_predicate(c.failure_event)
        self.torch_rng = torch.Generator()  # the models' initial weights and minibatches
        self.policy_rng = torch.Generator()  # the amortized policy's (amortized): training draws the same without it
        self._seed_generators(self.seed)
        self.models = SurvivalModels(self.obs_dim, self.actions, c, self.torch_rng, self.policy_rng)
        rewarded, valued = self.models.reward is not None, self.models.value is not None
        self.replay = ReplayBuffer(
            c.buffer_size, self.obs_dim, self.actions.shape, self.actions.dtype, rewarded, outcomes=valued
        )
        self.danger_memory = DangerMemory(c.danger_memory_size, self.obs_dim)
        self.choices = ChoiceMemory(c.amortized_memory_size, self.obs_dim) if c.amortized else None
        self.policy = PlanningPolicy(c, self.actions, self._decision_key)
        self._episode: Episode | None = None  # learn's episode in progress
        self._episodes: list[Episode] | None = None  # with a VecEnv, one per copy
        self._env_seeded = False
        self._learn_start = time.perf_counter()  # wall_s in the log counts from the start of each learn call

    def _seed_generators(self, seed: int) -> None:
        """The agent's random generators, all from ``seed`` (``torch_rng`` seeded in place: the models draw from it)."""
        # streams of their own, so that neither evaluating, predicting nor the amortized policy shifts what
        # training does (spawn(4)'s first three are spawn(3)'s: the fourth changed no earlier draw)
        streams = np.random.SeedSequence(seed).spawn(4)
        self.rng = np.random.default_rng(streams[0])  # training: exploration and the planner's samples
        self.predict_rng = np.random.default_rng(streams[1])  # predict(deterministic=False)
        self._decision_key = int(streams[2].generate_state(1)[0])  # seeds each deterministic decision
        self.torch_rng.manual_seed(int(self.rng.integers(2**62)))
        self.policy_rng.manual_seed(int(streams[3].generate_state(1, np.uint64)[0] >> np.uint64(2)))

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's: seed the agent's random generators with ``seed`` from now on (None: nothing changes).

        Exploration, the planner's samples, minibatches, ``predict``'s draws and its deterministic
        decisions follow ``seed`` as an agent made with it would from its start, and the env is reset from
        a seed drawn from them at its next episode (from ``seed`` itself if the agent has not learned yet);
        the models keep their weights; with a VecEnv, whose copies reset themselves, the episodes in
        progress are dropped and every copy is reset from it at the next ``learn``. Survive draws from no
        global generator (no ``np.random``,
        ``random`` or ``torch.manual_seed``), so unlike SB3's none is seeded.
        """
        if seed is None:
            return
        self.seed = int(seed)
        self._seed_generators(self.seed)
        self.policy = PlanningPolicy(self.config, self.actions, self._decision_key)
        self._env_seeded = False
        self._episodes = None  # a VecEnv is reseeded only by a reset of every copy

    def get_parameters(self) -> dict[str, dict[str, Any]]:
        """SB3's: copies of the learned networks' and their optimizers' state dicts by name
        (:meth:`survive.models.world.SurvivalModels.named_state_dicts`); :meth:`save` writes everything."""
        return self.models.named_state_dicts()

    @property
    def planner(self) -> Planner:
        """The planner decisions are made with (the config's; :meth:`set_planning` changes it)."""
        return self.policy.planner

    @property
    def epsilon(self) -> float:
        """Exploration probability at the current step (linear schedule)."""
        c = self.config
        progress = min(1.0, self.num_timesteps / c.epsilon_decay_steps) if c.epsilon_decay_steps else 1.0
        return c.epsilon_start + progress * (c.epsilon_end - c.epsilon_start)

    def learn(
        self,
        total_timesteps: int,
        callback: BaseCallback | Any = None,
        progress_bar: bool = False,
        reset_num_timesteps: bool = True,
        log_interval: int | None = 1,
        tb_log_name: str = "Survive",
    ) -> Survive:
        """Algorithm 1 for ``total_timesteps`` environment steps; returns self.

        With ``reset_num_timesteps=False`` the step count, the epsilon schedule and an episode in
        progress all carry on from the previous call. SB3's ``log_interval`` counts episodes, as its
        off-policy algorithms do: every ``log_interval``-th episode is written to TensorBoard and, with
        ``verbose=1``, printed (None: neither); ``progress.csv`` keeps every episode. ``tb_log_name``
        names this call's run folder in ``tensorboard_log`` (see the class; unused without it).
        """
        if self.env is None:
            raise ValueError("this agent has no env to learn in: pass one, e.g. Survive.load(path, env=...)")
        if not isinstance(total_timesteps, numbers.Integral) or total_timesteps < 0:
            raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
        if log_interval is not None and (not isinstance(log_interval, numbers.Integral) or log_interval < 1):
            raise ValueError(f"log_interval must be an integer >= 1 (episodes) or None, got {log_interval!r}")
        self.log_interval = log_interval
        if self.tensorboard_log is not None:
            self.logger.tensorboard_to(tensorboard_run(self.tensorboard_log, tb_log_name, reset_num_timesteps))
        if warning := failure_warning(self.env_id, self.config.failure):
            warnings.warn(warning, stacklevel=2)
        callback = (
            CallbackList([as_callback(callback), ProgressBarCallback()]) if progress_bar else as_callback(callback)
        )
        callback.init_callback(self)
        self._learn_start = time.perf_counter()
        vectorized = is_vec_env(self.env)
        if reset_num_timesteps or (self._episodes if vectorized else self._episode) is None:
            self.num_timesteps = 0 if reset_num_timesteps else self.num_timesteps
            if vectorized:
                self._start_episodes(self.env)
            else:
                self._start_episode(self.env)
        callback.on_training_start({"total_timesteps": int(total_timesteps)})
        try:
            with limit_threads(self.torch_threads):
                loop = self._algorithm_1_vectorized if vectorized else self._algorithm_1
                loop(self.env, int(total_timesteps), callback)
        finally:  # also when a step raises: the progress bar closes and the log is written out
            callback.on_training_end()
            self.logger.flush()
        return self

    def _algorithm_1(self, env: gym.Env, total_timesteps: int, callback: BaseCallback) -> None:
        """The loop of Algorithm 1, ``total_timesteps`` times (or until a callback says stop)."""
        for _ in range(total_timesteps):
            episode = self._episode
            assert episode is not None, "learn starts an episode before its first step"
            state = episode.states[-1]
            # the least dangerous predicted future, epsilon-greedy; the plan warm-starts the next step
            action, episode.plan = self.policy.decide(
                self.models.snapshot(), state[None], episode.plan, self.rng, self.epsilon
            )
            if self.choices is not None:  # what the amortized policy learns: the plan's first action
                self.choices.add(state[None], episode.plan[:, 0])
            taken = self.actions.to_env(action)  # as the env takes it
            obs, reward, terminated, truncated, info = env.step(taken[0])
            try:
                next_state = self._state(obs, f"env.step (training step {self.num_timesteps + 1})")
            except ObservationError:
                self._episode = None  # the env has moved past the last good state: continuing starts a new episode
                raise
            end = EpisodeEnd(obs, float(reward), bool(terminated), bool(truncated), info)
            if self._learn_from_step(episode, action[0], next_state, end):
                self._start_episode(env)
            if not callback.on_step(step_locals(next_state, taken, reward, terminated, truncated, info)):
                break

    def _algorithm_1_vectorized(self, env: Any, total_timesteps: int, callback: BaseCallback) -> None:
        """Algorithm 1 on every copy of an SB3 VecEnv at once, for at least ``total_timesteps`` steps of
        all copies together (SB3's count): one batched plan per step decides for every copy, each copy's
        transitions are stored and its episodes labelled and trained on as they end."""
        for _ in range(-(-total_timesteps // env.num_envs)):
            episodes = self._episodes
            assert episodes is not None, "learn starts the episodes before the first step"
            states = np.stack([episode.states[-1] for episode in episodes])
            # one plan for all copies, each warm-started by its own last plan
            actions, plans = self.policy.decide_each(
                self.models.snapshot(), states, [e.plan for e in episodes], self.rng, self.epsilon
            )
            if self.choices is not None:  # what the amortized policy learns: each plan's first action
                self.choices.add(states, plans[:, 0])
            taken = self.actions.to_env(actions)
            obs, rewards, dones, infos = env.step(taken)
            # SB3 says truncation in the info; the rest of a done is a termination
            truncated = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos]) & dones
            terminated = dones & ~truncated
            for i, episode in enumerate(episodes):  # the copies' steps, in order
                episode.plan = plans[i : i + 1]
                # SB3 has already reset a finished copy: the episode's last observation is in the info
                last = _terminal_observation(infos[i], i) if dones[i] else obs[i]
                end = EpisodeEnd(last, float(rewards[i]), bool(terminated[i]), bool(truncated[i]), infos[i])
                try:
                    next_state = self._state(last, f"VecEnv.step (training step {self.num_timesteps + 1}, copy {i})")
                    if self._learn_from_step(episode, actions[i], next_state, end):
                        first = self._state(obs[i], f"VecEnv.step's reset of copy {i}")
                        episodes[i] = Episode([first], info=_reset_info(env, i))
                except ObservationError:
                    self._episodes = None  # the copies have moved on: continuing starts new episodes
                    raise
            if not callback.on_step(batch_step_locals(obs, taken, rewards, terminated, truncated, infos)):
                break

    def _learn_from_step(self, episode: Episode, action: np.ndarray, next_state: np.ndarray, end: EpisodeEnd) -> bool:
        """One step of an episode: the transition stored (M <- M + <s_t, a_t, s_t+1>), then, where it ended
        the episode, its states labelled, remembered and trained on, else a failure event judged. True
        when the episode ended."""
        self.replay.add(episode.states[-1], action, next_state, end.reward)
        episode.states.append(next_state)
        self.num_timesteps += 1
        if end.terminated or end.truncated:
            self._learn_from_episode(episode.states, end, skip_first=episode.cut)
            return True
        self._judge_failure_event(episode, end.reward, end.info)  # a failure the game goes on after
        return False

    def _start_episode(self, env: gym.Env) -> None:
        self._episode = None  # a reset that fails leaves no episode in progress, not the last one's end state
        obs, info = env.reset(seed=self._reset_seed())
        self._episode = Episode([self._state(obs, "env.reset")], info=info)

    def _start_episodes(self, env: Any) -> None:
        """Reset every copy of a VecEnv (SB3 seeds copy i with seed + i) and start an episode in each."""
        self._episodes = None
        seed = self._reset_seed()
        if seed is not None:
            env.seed(seed)
        states = flatten_observations(env.reset(), self.obs_shape, "VecEnv.reset")[0]
        self._episodes = [Episode([state], info=_reset_info(env, i)) for i, state in enumerate(states)]

    def _reset_seed(self) -> int | None:
        """The seed of the env's next reset: the agent's seed at the start, one drawn from it for an env
        given later (after loading), None once the env has been seeded."""
        if self._env_seeded:
            return None
        self._env_seeded = True  # a new env, or one given after loading: seeded once, reproducibly
        fresh = self.num_timesteps == 0 and self.episodes == 0
        return self.seed if fresh else int(self.rng.integers(2**31))

    def _state(self, obs: Any, where: str) -> np.ndarray:
        """One observation as the models see it: (obs_dim,) float32 (an ObservationError if it is not one)."""
        return flatten_observations(obs, self.obs_shape, where)[0][0]

    def _learn_from_episode(self, states: list[np.ndarray], end: EpisodeEnd, skip_first: bool = False) -> None:
        """The end of an episode in Algorithm 1: label its states (Eq. 7), remember them, train the models.

        The config's failure predicate decides whether the episode failed; a termination that is not
        a failure (a landing) makes every state safe, a truncation leaves the head unlabelled.
        ``skip_first``: the first state was labelled already (it ended the stretch before a failure event).
        """
        failed = bool(self.is_failure(end))
        self.episodes += 1
        losses = self._remember_and_train(states, failed, bool(end.terminated), skip_first)
        shown = self.log_interval is not None and self.episodes % self.log_interval == 0
        self.logger.record(
            tensorboard=shown,
            timesteps=self.num_timesteps,
            episode=self.episodes,
            length=len(states) - 1,
            terminated=bool(end.terminated),
            failed=failed,
            failures=self.failures,
            epsilon=self.epsilon,
            wall_s=time.perf_counter() - self._learn_start,
            **losses,
        )
        if self.verbose and shown:
            print(f"episode {self.episodes}: {len(states) - 1} steps, {'failed' if failed else 'survived'}")

    def _judge_failure_event(self, episode: Episode, reward: float, info: dict[str, Any]) -> None:
        """After a step that did not end the episode: where the config's failure event holds (a life
        lost), learn from the states since the last cut as from a failed episode's, and go on from the
        state after the event. The episode's info becomes this step's either way."""
        before, episode.info = episode.info, info
        if self.is_failure_event is None or not self.is_failure_event(before, reward, info):
            return
        self._remember_and_train(episode.states, failed=True, terminated=False, skip_first=episode.cut)
        # the next stretch starts from the state the event led to, which is labelled once, here
        episode.states, episode.cut = episode.states[-1:], True

    def _remember_and_train(
        self, states: list[np.ndarray], failed: bool, terminated: bool, skip_first: bool = False
    ) -> dict[str, Any]:
        """Label states s_0..s_T (Eq. 7), remember them, count a failure, train the models; their losses.
        ``skip_first``: s_0 ended the stretch before (a failure event) and keeps the label it got there."""
        c = self.config
        horizon = c.reverse_horizon
        if failed and c.reverse_horizon_share is not None:  # H_r no longer than a share of the episode
            horizon = min(horizon, math.ceil(c.reverse_horizon_share * (len(states) - 1)))
        labels, known = danger_labels(len(states), failed, horizon, c.gamma, safe_end=terminated)
        known[0] &= not skip_first
        if failed and not c.keep_danger_memory:
            self.danger_memory.clear()  # the paper's μ: only the last failed episode
        self.danger_memory.add(np.stack(states), labels, known)
        if self.replay.has_outcomes:  # what the survival value bootstraps from
            self.replay.mark_end(FAILED if failed else ENDED_SAFELY if terminated else GOES_ON)
        self.failures += int(failed)
        return self.models.update(self.replay, self.danger_memory, len(states) - 1, self.choices)

    def observe_episode(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        reward: float,
        terminated: bool,
        truncated: bool,
        info: dict[str, Any] | None = None,
        rewards: np.ndarray | None = None,
    ) -> None:
        """Learn from an episode that another controller played (an SB3 agent, a person, a shield's choices).

        observations: (T + 1, *obs_shape), from the reset to the last; actions: (T, *action_shape) in the
        env's units, as passed to ``env.step``; reward, terminated, truncated and info: what the last step
        returned; rewards: (T,) every step's reward, needed only by the reward-aware objective. The
        episode is remembered, labelled and trained on as :meth:`learn` does at an episode's end.
        An episode of :meth:`learn`'s own in progress is dropped (its next call starts a new one).
        """
        if self.config.failure_event is not None:
            raise ValueError(
                f"observe_episode: failure_event={self.config.failure_event!r} is judged on every step's info, "
                "and an observed episode brings only its last step's; learn from it with failure_event=None"
            )
        states = flatten_observations(np.asarray(observations), self.obs_shape, "observe_episode")[0]
        actions = np.asarray(actions)
        needs_rewards = self.models.reward is not None
        step_rewards = check_observed_episode(states, actions, terminated, truncated, rewards, needs_rewards)
        internal = self.actions.from_env(actions)
        end = EpisodeEnd(observations[-1], float(reward), bool(terminated), bool(truncated), info or {})
        self._episode = self._episodes = None
        for t in range(len(internal)):
            self.replay.add(states[t], internal[t], states[t + 1], float(step_rewards[t]))
        self.num_timesteps += len(internal)
        with limit_threads(self.torch_threads):  # the models train at the episode's end
            self._learn_from_episode(list(states), end)

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The action for one observation (*obs_shape) or a batch (n, *obs_shape).

        Returns actions as the env takes them: () or (n,) ints for a Discrete space, (*action_shape) or
        (n, *action_shape) floats for a Box; and the state.

        ``deterministic=True`` takes the planner's action, and the same observation and state give the
        same action on every call (the planner's samples come from a generator seeded by the agent's
        seed and the row's own inputs, so a batch gets the actions its rows would get one by one, up to
        float rounding at near-ties);
        otherwise a random action replaces it with probability ``epsilon``, drawn from a generator of
        predict's own (training never sees it).

        As in SB3, the returned state (the plans: (n, plan_length) int64 for discrete actions,
        (n, plan_length, d) float32 in [-1, 1] for box actions) may go back in with the next
        observation; the planner then also tries the rest of its last plan (warm start). Rows where
        ``episode_start`` (n,) bool is True are planned from scratch, as is every row when no state is
        given: the plain ``action, _ = model.predict(obs)`` loop.
        """
        with limit_blas(self.torch_threads):
            states, single = flatten_observations(observation, self.obs_shape, "predict")
            actions, plans = self.policy.predict(
                self.models.snapshot(), states, state, episode_start, deterministic, self.predict_rng, self.epsilon
            )
        taken = self.actions.to_env(actions)
        return (taken[0] if single else taken), plans

    def danger(self, states: np.ndarray) -> np.ndarray:
        """The learned danger map: (n, *obs_shape) -> (n,) float32 in [0, 1] (or one state -> a float)."""
        batch, single = flatten_observations(states, self.obs_shape, "danger")
        with limit_blas(self.torch_threads):
            values = self.models.danger_of(batch)
        return values[0] if single else values

    def planned_dangers(self, states: np.ndarray) -> np.ndarray:
        """What the planner foresees after each candidate first action: (n, *obs_shape) or one observation
        -> (n, n_candidates) (one row for one observation); :meth:`survive.policy.PlanningPolicy.planned_dangers`."""
        batch = flatten_observations(states, self.obs_shape, "planned_dangers")[0]
        with limit_blas(self.torch_threads):
            return self.policy.planned_dangers(self.models.snapshot(), batch)

    def predict_rewards(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """The reward model's r(s, a, s') (objective='reward' only): states and next_states (n, *obs_shape),
        actions (n, *action_shape) in the env's units -> (n,) float32 predicted rewards."""
        if self.models.reward is None:
            raise ValueError("predict_rewards: this agent has no reward model (it needs objective='reward')")
        before = flatten_observations(states, self.obs_shape, "predict_rewards")[0]
        after = flatten_observations(next_states, self.obs_shape, "predict_rewards")[0]
        internal = self.actions.from_env(np.asarray(actions))
        with limit_blas(self.torch_threads):
            return self.models.rewards(before, internal, after)

    def predict_next_states(self, states: np.ndarray) -> np.ndarray:
        """The transition model's prediction for every candidate action (every action of a discrete
        space; for a box, the grid or no push and a full push either way along each axis):
        (n, *obs_shape) -> (n_candidates, n, obs_dim)."""
        return self.models.next_states(flatten_observations(states, self.obs_shape, "predict_next_states")[0])

    def set_planning(self, **fields: Any) -> None:
        """Decide with other planning settings from now on (``planner`` and the ``plan_*`` fields of
        :class:`SurviveConfig`), the models untouched: e.g. ``agent.set_planning(plan_horizon=10)``."""
        unknown = sorted(set(fields) - PLANNING_FIELDS)
        if unknown:
            raise ValueError(f"set_planning: {unknown} are not planning fields; it takes {sorted(PLANNING_FIELDS)}")
        self.config = self.models.config = self.config.replace(**fields)  # the models' fields are unchanged
        self.actions = action_set(self.action_space, grid=self.config.plan_box_sampling == "grid")
        self.policy = PlanningPolicy(self.config, self.actions, self._decision_key)

    def set_log_dir(self, log_dir: str | Path | None) -> None:
        """Write ``progress.csv`` (appending to one that exists) and TensorBoard events to ``log_dir`` from now on."""
        self.logger.flush()
        self.logger = EpisodeLogger(log_dir)

    def get_env(self) -> Any:
        return self.env

    def set_env(self, env: str | gym.Env | VecEnv) -> None:
        """Learn in ``env`` (an id, a ``gymnasium.Env`` or an SB3 VecEnv) from now on; its spaces must
        match the agent's."""
        made: Any = make_learning_env(env)
        if made.observation_space.shape != self.observation_space.shape or made.action_space != self.action_space:
            raise ValueError(
                f"the env's spaces {made.observation_space}, {made.action_space} do not match the agent's "
                f"{self.observation_space}, {self.action_space}"
            )
        self.env, self._episode, self._episodes, self._env_seeded = made, None, None, False
        self.env_id = self.env_id or env_id_of(made)

    def state_dict(self) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, Any]]:
        """What a saved agent holds: tensors by group and JSON-ready metadata.

        ``weights``: the models (normalizer statistics included); ``memory``: replay buffer, danger
        memory, optimizer moments and the torch generator. The metadata holds counters, NumPy generators
        and optimizer step counts. An episode in progress is not included: learning after a load starts
        a new one.
        """
        return agent_state(self)

    def load_state_dict(self, tensors: dict[str, dict[str, torch.Tensor]], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`, strict: a missing, extra or misshapen entry raises.

        Weights that do not fit raise a RuntimeError; anything else wrong a KeyError or ValueError.
        """
        load_agent_state(self, tensors, meta)

    def save(self, path: str | Path) -> Path:
        """Write the agent to the folder ``path``: weights and memories as safetensors, the rest as JSON."""
        return save_agent(self, Path(path))

    @classmethod
    def load(cls, path: str | Path, env: str | gym.Env | VecEnv | None = None, open_env: bool = True) -> Survive:
        """Read an agent written by :meth:`save`; ``env`` defaults to a new env of the saved id (none with
        ``open_env=False``: an agent that only predicts, or learns from others' episodes)."""
        return load_agent(cls, Path(path), env, open_env)


def _terminal_observation(info: dict[str, Any], copy: int) -> Any:
    """The last observation of a VecEnv copy's finished episode (SB3 has already reset the copy)."""
    if "terminal_observation" not in info:
        raise ValueError(
            f"VecEnv.step: copy {copy} finished an episode but its info has no 'terminal_observation' (where "
            f"Stable-Baselines3's VecEnvs put the episode's last observation); its keys: {sorted(info)}"
        )
    return info["terminal_observation"]


def _reset_info(env: Any, copy: int) -> dict[str, Any]:
    """The info of a VecEnv copy's last reset (SB3's ``reset_infos``; empty where the VecEnv keeps none)."""
    infos = getattr(env, "reset_infos", None)
    return dict(infos[copy]) if infos is not None and copy < len(infos) else {}
