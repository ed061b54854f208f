"""The Survive agent (paper Algorithm 1) behind Stable-Baselines3's API."""

from __future__ import annotations

import numbers
import time
import warnings
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from survive.actions import action_set
from survive.callbacks import BaseCallback, as_callback, step_locals
from survive.config import PLANNING_FIELDS, SurviveConfig
from survive.envs import (
    ObservationError,
    check_same_spaces,
    check_spaces,
    env_id_of,
    env_kwargs_of,
    flatten_observations,
    make_learning_env,
)
from survive.episodes import Episode, check_observed_episode
from survive.experience import Experience, Stretch
from survive.failure import EpisodeEnd, failure_warning, no_failure_warning
from survive.logger import EpisodeLogger, tensorboard_run
from survive.models.world import SurvivalModels
from survive.planning import Planner, WorldModel
from survive.policy import PlanningPolicy
from survive.seeding import Generators
from survive.serialization import agent_state, load_agent, load_agent_state, save_agent
from survive.threads import DEFAULT_THREADS, limit_blas, limit_threads
from survive.vec_env import as_vec_env, copy_ends, first_episodes, next_episode, where

if TYPE_CHECKING:  # Stable-Baselines3 is an extra: its VecEnv names a type, nothing is imported at run time
    from stable_baselines3.common.vec_env import VecEnv


class Survive:
    """Model-based survival: learn where failure lies, then steer away from it.

    Args:
        env: an env id such as ``"CartPole-v1"``, a ``gymnasium.Env``, or a Stable-Baselines3 VecEnv
            (``make_vec_env("CartPole-v1", n_envs=4)``: one batched plan steps every copy). Box observations
            of any shape and dtype (flattened to float32), Discrete or bounded Box actions. Without an env
            (to predict, or to load into): :meth:`from_spaces`.
        config: hyperparameters; ``SurviveConfig()`` when omitted.
        seed: seeds the initial weights, minibatches, exploration, the planner and the env's first reset
            (:class:`survive.seeding.Generators`); None draws one.
        log_dir: where ``progress.csv`` (and TensorBoard events, when installed) are written.
        verbose: 1 prints a line per episode (per ``log_interval`` episodes of :meth:`learn`).
        torch_threads: threads PyTorch and NumPy's BLAS may use in ``learn`` (both), ``predict`` and
            ``danger`` (the BLAS), restored afterwards; None leaves the libraries' own settings.
        tensorboard_log: SB3's: each :meth:`learn` call writes its TensorBoard events to a run folder of its
            own in this folder (``Survive_1``, ``Survive_2``, ...; the last goes on with
            ``reset_num_timesteps=False``) instead of to ``log_dir``.
        env_kwargs: keyword arguments for ``gym.make`` where ``env`` is an id (SB3's ``make_vec_env`` name):
            ``Survive("survive.games:FlappyBird-v0", env_kwargs={"use_lidar": False})``. Those an env instance
            was made with are read from its spec; either way they are saved with the agent (``env_kwargs``),
            and :meth:`load` makes the same env again.
        **overrides: config fields to change, e.g. ``Survive("CartPole-v1", reverse_horizon=15)``.

    The learned models and their optimizers are ``models`` (:class:`survive.models.world.SurvivalModels`),
    the memories ``experience`` (:class:`survive.experience.Experience`), decisions ``policy``'s
    (:class:`survive.policy.PlanningPolicy`).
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
        env_kwargs: dict[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        if env is None:
            raise ValueError(
                "Survive needs an env (an id, a gymnasium.Env or an SB3 VecEnv); without one use Survive.from_spaces"
            )
        self.env: Any = make_learning_env(env, env_kwargs)  # a gymnasium.Env or an SB3 VecEnv
        self.env_id = env if isinstance(env, str) else env_id_of(self.env)
        self.env_kwargs = env_kwargs_of(self.env)  # saved with the agent, so that load makes the same env
        config = config or SurviveConfig()
        config = config.replace(**overrides) if overrides else config
        spaces = self.env.observation_space, self.env.action_space
        self._setup(*spaces, config, seed, log_dir, verbose, torch_threads, tensorboard_log)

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
        agent.env, agent.env_id, agent.env_kwargs = None, env_id, {}
        agent._setup(observation_space, action_space, config, seed, log_dir, verbose, torch_threads, tensorboard_log)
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
        tensorboard_log: str | Path | None,
    ) -> None:
        """Models, memories, policy and random generators, from the spaces and the config."""
        check_spaces(observation_space, action_space)
        self.observation_space, self.action_space = observation_space, action_space
        self.config = c = config or SurviveConfig()
        self.config_source: dict[str, Any] | None = None  # saved: where survive train took the config from
        self.seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        self.verbose, self.torch_threads, self.tensorboard_log = verbose, torch_threads, tensorboard_log
        self.logger = EpisodeLogger(log_dir)
        self.log_interval: int | None = 1  # learn's: episodes between TensorBoard points and printed lines
        self.num_timesteps = self.episodes = self.failures = 0
        # the latest ends, True where one failed: epsilon_failing's exploration (saved with the agent)
        self.recent_failed: deque[bool] = deque(maxlen=c.epsilon_failing_episodes)
        self.obs_shape: tuple[int, ...] = tuple(observation_space.shape or ())
        self.obs_dim = int(np.prod(self.obs_shape))
        self.actions = action_set(action_space, c.plan_box_sampling == "grid", c.action_levels)  # index or [-1, 1]^d
        self.random = Generators(self.seed)
        self.models = SurvivalModels(self.obs_dim, self.actions, c, self.random.torch, self.random.policy)
        rewarded, valued = self.models.reward is not None, self.models.value is not None
        self.experience = e = Experience(c, self.obs_dim, self.actions, rewarded, valued)
        # SB3's replay_buffer, and beside it the danger map's labelled states and the planner's decisions
        self.replay, self.danger_memory, self.choices = e.replay, e.danger_memory, e.choices
        self.policy = PlanningPolicy(c, self.actions, self.random.decision_key)
        self._episodes: list[Episode] | None = None  # learn's episodes in progress, one per copy of the env
        self._learn_start = time.perf_counter()  # wall_s in the log counts from the start of each learn call

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's: every draw follows ``seed`` from now on as an agent made with it would from its start (None:
        nothing changes); the models keep their weights, the episodes in progress are dropped, and the next
        ``learn`` resets the env from a seed drawn from it (:class:`survive.seeding.Generators`)."""
        if seed is None:
            return
        self.seed = int(seed)
        self.random.reseed(self.seed)
        self.policy = PlanningPolicy(self.config, self.actions, self.random.decision_key)
        self._episodes = None  # an env is reseeded only by a reset of every copy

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
        """Exploration probability at the current step and the latest ends (:meth:`SurviveConfig.epsilon_at`)."""
        return self.config.epsilon_at(self.num_timesteps, self.recent_failed)

    def learn(
        self,
        total_timesteps: int,
        callback: BaseCallback | Any = None,
        progress_bar: bool = False,
        reset_num_timesteps: bool = True,
        log_interval: int | None = 1,
        tb_log_name: str = "Survive",
    ) -> Survive:
        """Algorithm 1 for ``total_timesteps`` environment steps; returns self. SB3's arguments:
        ``reset_num_timesteps=False`` carries on the step count, the epsilon schedule and the episodes in
        progress; ``log_interval`` counts episodes between TensorBoard points and printed lines (None:
        neither; ``progress.csv`` keeps every one); ``tb_log_name`` names the run in ``tensorboard_log``."""
        _check_learn(self.env, total_timesteps, log_interval)
        self.log_interval = log_interval
        if self.tensorboard_log is not None:
            self.logger.tensorboard_to(tensorboard_run(self.tensorboard_log, tb_log_name, reset_num_timesteps))
        if warning := failure_warning(self.env_id, self.config.failure):
            warnings.warn(warning, stacklevel=2)
        callback = as_callback(callback, progress_bar)
        callback.init_callback(self)
        self._learn_start = time.perf_counter()
        env = as_vec_env(self.env)  # a gymnasium.Env as a VecEnv of one copy: one loop for both, as in SB3
        if reset_num_timesteps or self._episodes is None:
            self.num_timesteps = 0 if reset_num_timesteps else self.num_timesteps
            self._episodes = None  # a reset that fails leaves no episode in progress, not the last one's end
            fresh = self.num_timesteps == 0 and self.episodes == 0
            self._episodes = first_episodes(env, self.random.env_seed(fresh), self.obs_shape)
        callback.on_training_start({"total_timesteps": int(total_timesteps)})
        try:
            with limit_threads(self.torch_threads):
                self._algorithm_1(env, int(total_timesteps), callback)
        finally:  # also when a step raises: the progress bar closes and the log is written out
            callback.on_training_end()
            self.logger.flush()
        c = self.config
        if warning := no_failure_warning(self.episodes, self.failures, c.failure, c.failure_event):
            warnings.warn(warning, stacklevel=2)
        return self

    def _algorithm_1(self, env: Any, total_timesteps: int, callback: BaseCallback) -> None:
        """Algorithm 1 on every copy of ``env`` at once, for ``total_timesteps`` steps of all copies together
        (SB3's count) or until a callback says stop; each copy's episodes are learned from as they end."""
        for _ in range(-(-total_timesteps // env.num_envs)):
            episodes = self._episodes
            assert episodes is not None, "learn starts the episodes before the first step"
            states = np.stack([episode.states[-1] for episode in episodes])
            # the least dangerous predicted future, epsilon-greedy; the plan warm-starts the copy's next step
            actions, plans = self.policy.decide_each(
                self.models.snapshot(), states, [e.plan for e in episodes], self.random.training, self.epsilon
            )
            if self.choices is not None:  # what the amortized policy learns: each plan's first action
                self.choices.add(states, plans[:, 0])
            taken = self.actions.to_env(actions)  # as the env takes them
            obs, rewards, dones, infos = env.step(taken)
            ends = copy_ends(obs, rewards, dones, infos)
            for i, (episode, end) in enumerate(zip(episodes, ends)):  # the copies' steps, in order
                episode.plan = plans[i : i + 1]
                try:
                    next_state = _state(end.observation, self.obs_shape, where(env, "step", self.num_timesteps + 1, i))
                    self.num_timesteps += 1
                    stretch = self.experience.record(episode, actions[i], next_state, end)  # M <- M + <s, a, s'>
                    if stretch is not None:  # an episode ended, or a failure event cut it
                        self._learn_from(stretch)
                    if dones[i]:
                        episodes[i] = next_episode(env, obs[i], i, self.obs_shape)
                except ObservationError:
                    self._episodes = None  # the env has moved past the last good state: continuing starts anew
                    raise
            if not callback.on_step(step_locals(obs, taken, ends)):
                break

    def _learn_from(self, stretch: Stretch) -> None:
        """Algorithm 1 where an episode ends: its states labelled (Eq. 7) and remembered, the models trained."""
        self.experience.remember(stretch)
        self.failures += int(stretch.failed)
        self.episodes += int(stretch.ends_episode)
        if stretch.failed or stretch.ends_episode:
            self.recent_failed.append(stretch.failed)
        losses = self.models.update(self.experience.memories, stretch.steps)
        if not stretch.ends_episode:  # a failure event's stretch: the episode goes on
            return
        shown = self.log_interval is not None and self.episodes % self.log_interval == 0
        self.logger.record(
            tensorboard=shown,
            timesteps=self.num_timesteps,
            episode=self.episodes,
            length=stretch.steps,
            terminated=stretch.terminated,
            failed=stretch.failed,
            failures=self.failures,
            epsilon=self.epsilon,
            wall_s=time.perf_counter() - self._learn_start,
            **losses,
        )
        if self.verbose and shown:
            print(f"episode {self.episodes}: {stretch.steps} steps, {'failed' if stretch.failed else 'survived'}")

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
        """Learn from an episode another controller played (an SB3 agent, a person, a shield's choices), as
        :meth:`learn` does at an episode's end; an episode of :meth:`learn`'s own in progress is dropped.

        observations: (T + 1, *obs_shape), from the reset to the last; actions: (T, *action_shape) as
        passed to ``env.step``; reward, terminated, truncated and info: what the last step returned;
        rewards: (T,) every step's reward, needed only by the reward-aware objective.
        """
        states, actions, step_rewards = check_observed_episode(
            self.config, self.obs_shape, observations, actions, terminated, truncated, rewards
        )
        end = EpisodeEnd(observations[-1], float(reward), bool(terminated), bool(truncated), info or {})
        self._episodes = None
        self.num_timesteps += len(actions)
        with limit_threads(self.torch_threads):  # the models train at the episode's end
            self._learn_from(self.experience.observed(states, self.actions.from_env(actions), step_rewards, end))

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The action for one observation (*obs_shape) or a batch (n, *obs_shape), as the env takes it (()
        or (n,) ints for a Discrete space, (*action_shape) or (n, *action_shape) floats for a Box), and the state.

        ``deterministic=True`` takes the planner's action, the same for the same observation and state on
        every call (its samples are seeded by the agent's seed and the row's own inputs, so a batch gets
        what its rows would get one by one, up to float rounding at near-ties); otherwise a random action
        replaces it with probability ``epsilon``, from a generator of predict's own.

        As in SB3, the returned state (the plans: (n, plan_length) int64 for discrete actions, (n,
        plan_length, d) float32 in [-1, 1] for box actions) may go back in with the next observation, and
        the planner then also tries the rest of its last plan (warm start). Rows where ``episode_start``
        (n,) bool is True are planned from scratch, as is every row without a state (SB3's plain loop).
        """
        with limit_blas(self.torch_threads):
            return self.predict_through(self.models.snapshot(), observation, state, episode_start, deterministic)

    def predict_through(
        self,
        world: WorldModel,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` with ``world`` in the learned models' place: the same planner, exploration and
        state, planning through another :class:`survive.planning.WorldModel` (:mod:`survive.diagnostics`:
        the simulator itself, the env's own rule as the danger map)."""
        states, single = flatten_observations(observation, self.obs_shape, "predict")
        actions, plans = self.policy.predict(
            world, states, state, episode_start, deterministic, self.random.predict, self.epsilon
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
        self.config = self.config.replace(**fields)  # what the models learn with is not among them
        self.actions = action_set(self.action_space, self.config.plan_box_sampling == "grid", self.config.action_levels)
        self.policy = PlanningPolicy(self.config, self.actions, self.random.decision_key)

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
        check_same_spaces(made, self.observation_space, self.action_space)
        self.env, self._episodes, self.random.env_seeded = made, None, False
        if self.env_id is None:
            self.env_id, self.env_kwargs = env_id_of(made), env_kwargs_of(made)

    def state_dict(self) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, Any]]:
        """What a saved agent holds (:func:`survive.serialization.agent_state`): tensors by group (``weights``,
        ``memory``) and JSON-ready metadata; an episode in progress is not included."""
        return agent_state(self)

    def load_state_dict(self, tensors: dict[str, dict[str, torch.Tensor]], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`, strict: weights that do not fit raise a RuntimeError, any other
        missing, extra or misshapen entry a KeyError or ValueError."""
        load_agent_state(self, tensors, meta)

    def save(self, path: str | Path) -> Path:
        """Write the agent to the folder ``path``: weights and memories as safetensors, the rest as JSON."""
        return save_agent(self, Path(path))

    @classmethod
    def load(cls, path: str | Path, env: str | gym.Env | VecEnv | None = None, open_env: bool = True) -> Survive:
        """Read an agent written by :meth:`save`; ``env`` defaults to a new env of the saved id (none with
        ``open_env=False``: an agent that only predicts, or learns from others' episodes)."""
        return load_agent(cls, Path(path), env, open_env)


def _check_learn(env: Any, total_timesteps: Any, log_interval: Any) -> None:
    if env is None:
        raise ValueError("this agent has no env to learn in: pass one, e.g. Survive.load(path, env=...)")
    if not isinstance(total_timesteps, numbers.Integral) or total_timesteps < 0:
        raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
    if log_interval is not None and (not isinstance(log_interval, numbers.Integral) or log_interval < 1):
        raise ValueError(f"log_interval must be an integer >= 1 (episodes) or None, got {log_interval!r}")


def _state(obs: Any, obs_shape: tuple[int, ...], where: str) -> np.ndarray:
    """One observation as the models see it: (obs_dim,) float32 (an ObservationError if it is not one)."""
    return flatten_observations(obs, obs_shape, where)[0][0]
