"""The Survive agent (paper Algorithm 1) behind Stable-Baselines3's API."""

from __future__ import annotations

import math
import numbers
import time
import warnings
import zlib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from survive.actions import action_set
from survive.batch_random import Random, RowGenerators
from survive.buffers import DangerMemory, ReplayBuffer
from survive.callbacks import BaseCallback, CallbackList, ProgressBarCallback, as_callback
from survive.config import SurviveConfig
from survive.envs import ObservationError, check_spaces, flatten_observations, make_env
from survive.failure import EpisodeEnd, failure_predicate, failure_warning
from survive.labels import bootstrap_labels, danger_labels
from survive.logger import EpisodeLogger
from survive.models import ConditionedTransitionModel, DangerModel, PerActionTransitionModel, RewardModel
from survive.models.snapshot import Snapshot, snapshot
from survive.planning import greedy_continuations, make_planner, one_step, sequence_scores
from survive.threads import DEFAULT_THREADS, limit_blas, limit_threads

DEFAULT_TORCH_THREADS = DEFAULT_THREADS
"""Threads PyTorch and NumPy's BLAS may use while Survive learns and plans (:mod:`survive.threads`)."""


class Survive:
    """Model-based survival: learn where failure lies, then steer away from it.

    Args:
        env: an env id such as ``"CartPole-v1"`` or a ``gymnasium.Env``: Box observations of any shape
            and dtype (flattened to float32), Discrete or bounded Box actions. To build an agent without
            an env (to predict with, or to load into), use :meth:`from_spaces`.
        config: hyperparameters; ``SurviveConfig()`` when omitted.
        seed: seeds the models' initial weights, minibatches, exploration, the planner and the env's
            first reset. None draws one.
        log_dir: where ``progress.csv`` (and TensorBoard events, when installed) are written.
        verbose: 1 prints a line per episode.
        torch_threads: threads PyTorch and NumPy's BLAS may use in ``learn`` (both), ``predict`` and
            ``danger`` (the BLAS), restored afterwards; None leaves the libraries' own settings.
        **overrides: config fields to change, e.g. ``Survive("CartPole-v1", reverse_horizon=15)``.
    """

    def __init__(
        self,
        env: str | gym.Env,
        config: SurviveConfig | None = None,
        seed: int | None = None,
        log_dir: str | Path | None = None,
        verbose: int = 0,
        torch_threads: int | None = DEFAULT_TORCH_THREADS,
        **overrides: Any,
    ) -> None:
        if env is None:
            raise ValueError("Survive needs an env (an id or a gymnasium.Env); without one use Survive.from_spaces")
        self.env: gym.Env | None = make_env(env)
        self.env_id = env if isinstance(env, str) else getattr(self.env.spec, "id", None)
        config = config or SurviveConfig()
        config = config.replace(**overrides) if overrides else config
        self._setup(self.env.observation_space, self.env.action_space, config, seed, log_dir, verbose, torch_threads)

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
        torch_threads: int | None = DEFAULT_TORCH_THREADS,
    ) -> Survive:
        """An agent for these spaces with no env: it predicts, and learns once given one (``set_env``)."""
        agent = cls.__new__(cls)
        agent.env, agent.env_id = None, env_id
        agent._setup(observation_space, action_space, config, seed, log_dir, verbose, torch_threads)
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
        """Models, optimizers, memories, planner and random generators, from the spaces and the config."""
        check_spaces(observation_space, action_space)
        self.observation_space, self.action_space = observation_space, action_space
        self.config = c = config or SurviveConfig()
        self.seed = int(np.random.SeedSequence().generate_state(1)[0]) if seed is None else int(seed)
        self.verbose, self.torch_threads = verbose, torch_threads
        self.logger = EpisodeLogger(log_dir)
        self.num_timesteps = self.episodes = self.failures = 0
        self.obs_shape: tuple[int, ...] = tuple(observation_space.shape or ())
        self.obs_dim = int(np.prod(self.obs_shape))
        # the internal form of actions: int index or [-1, 1]^d
        self.actions = action_set(action_space, grid=c.plan_box_sampling == "grid")
        self.is_failure = failure_predicate(c.failure)
        kind = c.transition_model
        if kind == "auto":
            kind = "conditioned" if self.actions.continuous else "per_action"
        if kind == "per_action" and self.actions.continuous:
            raise ValueError(
                f"transition_model='per_action' needs a Discrete action space, got {action_space}; "
                "use 'conditioned' (or 'auto') for Box actions"
            )
        # three streams, so that neither evaluating nor predicting shifts what training does
        streams = np.random.SeedSequence(self.seed).spawn(3)
        self.rng = np.random.default_rng(streams[0])  # training: exploration and the planner's samples
        self.predict_rng = np.random.default_rng(streams[1])  # predict(deterministic=False)
        self._decision_key = int(streams[2].generate_state(1)[0])  # seeds each deterministic decision
        self.torch_rng = torch.Generator().manual_seed(int(self.rng.integers(2**62)))
        self.transition_model: PerActionTransitionModel | ConditionedTransitionModel = (
            PerActionTransitionModel(self.obs_dim, self.actions.n_candidates, c.transition_hidden, self.torch_rng)
            if kind == "per_action"
            else ConditionedTransitionModel(self.obs_dim, self.actions, c.transition_hidden, self.torch_rng)
        )
        self.danger_model = DangerModel(self.obs_dim, c.danger_hidden, c.danger_prior, self.torch_rng)
        self.transition_optimizer = torch.optim.Adam(self.transition_model.parameters(), lr=c.transition_lr)
        self.danger_optimizer = torch.optim.Adam(self.danger_model.parameters(), lr=c.danger_lr)
        # the reward-aware objective's reward model (none for the paper's: nothing of it is drawn or kept)
        rewarded = c.objective == "reward"
        self.reward_model = (
            RewardModel(self.obs_dim, self.actions, c.reward_hidden, self.torch_rng) if rewarded else None
        )
        self.reward_optimizer = (
            None if self.reward_model is None else torch.optim.Adam(self.reward_model.parameters(), lr=c.reward_lr)
        )
        self.replay = ReplayBuffer(c.buffer_size, self.obs_dim, self.actions.shape, self.actions.dtype, rewarded)
        self.danger_memory = DangerMemory(c.danger_memory_size, self.obs_dim)
        self.planner = make_planner(c, continuous=self.actions.continuous)
        self._obs: np.ndarray | None = None  # the observation the next training step acts on
        self._plan: np.ndarray | None = None  # the planner's last plan in training, warm-starting the next step
        self._episode_states: list[np.ndarray] = []
        self._env_seeded = False
        self._learn_start = time.perf_counter()  # wall_s in the log counts from the start of each learn call
        self._losses: dict[str, float | None] = {"transition_loss": None, "danger_loss": None}
        if rewarded:
            self._losses["reward_loss"] = None
        self._snapshot: Snapshot | None = None  # NumPy copy for planning, rebuilt after training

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
    ) -> Survive:
        """Algorithm 1 for ``total_timesteps`` environment steps; returns self.

        With ``reset_num_timesteps=False`` the step count, the epsilon schedule and an episode in
        progress all carry on from the previous call.
        """
        env, callback = self._check_learn(total_timesteps, callback, progress_bar)
        if reset_num_timesteps or self._obs is None:
            self.num_timesteps = 0 if reset_num_timesteps else self.num_timesteps
            self._start_episode()
        callback.on_training_start({"total_timesteps": int(total_timesteps)})
        try:
            self._steps(env, int(total_timesteps), callback)
        finally:  # also when a step raises: the progress bar closes and the log is written out
            callback.on_training_end()
            self.logger.flush()
        return self

    def _steps(self, env: gym.Env, total_timesteps: int, callback: BaseCallback) -> None:
        """The loop of Algorithm 1, ``total_timesteps`` times (or until a callback says stop)."""
        with limit_threads(self.torch_threads):
            for _ in range(total_timesteps):
                state = self._current_state()
                # the least dangerous predicted future, epsilon-greedy; training keeps its plan (warm start)
                action, self._plan = self._decide(state[None], self._plan, self.rng, deterministic=False)
                obs, reward, terminated, truncated, info = env.step(self.actions.to_env(action[0]))
                try:
                    next_state = self._check(obs, f"env.step (training step {self.num_timesteps + 1})")[0]
                except ObservationError:
                    self._obs = None  # the env has moved past the last good state: continuing starts a new episode
                    raise
                end = EpisodeEnd(obs, float(reward), bool(terminated), bool(truncated), info)
                self._record(state, action[0], next_state, end, float(reward))  # at an end: label, remember, train
                if terminated or truncated:
                    self._start_episode()
                taken = self.actions.to_user(action)  # as the env took it
                if not callback.on_step(_step_locals(next_state, taken, reward, terminated, truncated, info)):
                    break

    def _check_learn(self, total_timesteps: int, callback: Any, progress_bar: bool) -> tuple[gym.Env, BaseCallback]:
        if self.env is None:
            raise ValueError("this agent has no env to learn in: pass one, e.g. Survive.load(path, env=...)")
        if not isinstance(total_timesteps, numbers.Integral) or total_timesteps < 0:
            raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
        callback = as_callback(callback)
        warning = failure_warning(self.env_id, self.config.failure)
        if self.config.failure == "never":
            warning = "failure='never': no episode can fail, so the danger map has nothing to learn from"
        if warning:
            warnings.warn(warning, stacklevel=3)
        if progress_bar:
            callback = CallbackList([callback, ProgressBarCallback()])
        callback.init_callback(self)
        self._learn_start = time.perf_counter()
        return self.env, callback

    def _current_state(self) -> np.ndarray:
        assert self._obs is not None, "learn starts an episode before its first step"
        return self._obs

    def _record(
        self, state: np.ndarray, action: np.ndarray, next_state: np.ndarray, end: EpisodeEnd | None, reward: float
    ) -> None:
        """One step of experience, the agent's own or another's: remembered, and at an episode's end
        (``end``, None before it) labelled (Eq. 7) and trained on. ``action`` is internal."""
        self.replay.add(state, action, next_state, reward)
        self._episode_states.append(next_state)
        self.num_timesteps += 1
        if end is not None and (end.terminated or end.truncated):
            self._end_episode(end)
            self._obs = None
        else:
            self._obs = next_state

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
        states, actions = self._check(np.asarray(observations), "observe_episode"), np.asarray(actions)
        if len(states) != len(actions) + 1 or len(actions) < 1:
            raise ValueError(
                f"observe_episode: an episode of T >= 1 steps has T + 1 observations and T actions, got "
                f"{len(states)} observations and {len(actions)} actions"
            )
        if not (terminated or truncated):
            raise ValueError("observe_episode: a finished episode ends terminated or truncated; got neither")
        if rewards is None and self.reward_model is not None:
            raise ValueError("observe_episode: objective='reward' learns from every step's reward; pass rewards=(T,)")
        step_rewards = np.zeros(len(actions)) if rewards is None else np.asarray(rewards, dtype=np.float64)
        if step_rewards.shape != (len(actions),) or not np.isfinite(step_rewards).all():
            raise ValueError(
                f"observe_episode: rewards must be {len(actions)} finite numbers, one per step, got {step_rewards!r}"
            )
        internal = self.actions.from_user(actions)
        end = EpisodeEnd(observations[-1], float(reward), bool(terminated), bool(truncated), info or {})
        self._begin_episode(states[0])
        with limit_threads(self.torch_threads):  # the models train at the episode's end
            for t in range(len(internal)):
                last = t == len(internal) - 1
                self._record(states[t], internal[t], states[t + 1], end if last else None, float(step_rewards[t]))

    def _start_episode(self) -> None:
        assert self.env is not None
        seed = None
        if not self._env_seeded:  # a new env, or one given after loading: seed it once, reproducibly
            fresh = self.num_timesteps == 0 and self.episodes == 0
            seed = self.seed if fresh else int(self.rng.integers(2**31))
            self._env_seeded = True
        self._obs = None  # a reset that fails leaves no episode in progress, not the last one's end state
        obs, _ = self.env.reset(seed=seed)
        self._begin_episode(self._check(obs, "env.reset")[0])

    def _begin_episode(self, state: np.ndarray) -> None:
        self._obs = state
        self._episode_states = [state]
        self._plan = None

    def _end_episode(self, end: EpisodeEnd) -> None:
        """Label the finished episode's states (Eq. 7), remember them, and train both models.

        The config's failure predicate decides whether the episode failed; a termination that is not
        a failure (a landing) makes every state safe, a truncation leaves the head unlabelled.
        """
        states = np.stack(self._episode_states)
        failed = bool(self.is_failure(end))
        c = self.config
        horizon = c.reverse_horizon
        if failed and c.reverse_horizon_share is not None:  # H_r no longer than a share of the episode
            horizon = min(horizon, math.ceil(c.reverse_horizon_share * (len(states) - 1)))
        labels, known = danger_labels(len(states), failed, horizon, c.gamma, safe_end=end.terminated)
        if failed and not c.keep_danger_memory:
            self.danger_memory.clear()  # the paper's μ: only the last failed episode
        self.danger_memory.add(states, labels, known)
        self.episodes += 1
        self.failures += int(failed)
        self._train(len(states) - 1)
        wall_s = time.perf_counter() - self._learn_start
        self.logger.record(
            timesteps=self.num_timesteps,
            episode=self.episodes,
            length=len(states) - 1,
            terminated=end.terminated,
            failed=failed,
            failures=self.failures,
            epsilon=self.epsilon,
            wall_s=wall_s,
            **self._losses,
        )
        if self.verbose:
            print(f"episode {self.episodes}: {len(states) - 1} steps, {'failed' if failed else 'survived'}")

    def _gradient_steps(self, maximum: int, episode_steps: int) -> int:
        """The gradient steps after an episode of ``episode_steps`` steps (``gradient_steps_per_env_step``)."""
        ratio = self.config.gradient_steps_per_env_step
        return maximum if ratio is None else min(maximum, math.ceil(ratio * max(1, episode_steps)))

    def _train(self, episode_steps: int) -> None:
        c = self.config
        self._snapshot = None
        if c.normalize:
            states, next_states = (torch.from_numpy(self.replay.view(k)) for k in ("states", "next_states"))
            self.transition_model.fit_normalizers(states, next_states)
            self.danger_model.normalizer.fit(states)
        if c.transition_gradient_steps:
            self._losses["transition_loss"] = _fit(
                self.transition_optimizer,
                self._gradient_steps(c.transition_gradient_steps, episode_steps),
                lambda: self.transition_model.loss(*self.replay.sample(c.transition_batch_size, self.torch_rng)),
            )
        if self.danger_memory.ready and c.danger_gradient_steps:
            self._losses["danger_loss"] = _fit(
                self.danger_optimizer,
                self._gradient_steps(c.danger_gradient_steps, episode_steps),
                lambda: self._danger_loss(*self.danger_memory.sample(c.danger_batch_size, self.torch_rng)),
            )
        if self.reward_model is not None and self.reward_optimizer is not None and c.transition_gradient_steps:
            reward_model = self.reward_model  # trained beside the transition models, with their sizes
            if c.normalize:
                reward_model.fit_normalizers(*(torch.from_numpy(self.replay.view(k)) for k in ("states", "rewards")))
            self._losses["reward_loss"] = _fit(
                self.reward_optimizer,
                self._gradient_steps(c.transition_gradient_steps, episode_steps),
                lambda: reward_model.loss(*self.replay.sample_rewarded(c.transition_batch_size, self.torch_rng)),
            )

    def _danger_loss(self, states: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the episode labels, raised by the model's one-step backup if enabled."""
        if self.config.danger_bootstrap:
            with torch.no_grad():
                next_states = self.transition_model.predict_all(states)  # (n_candidates, batch, obs_dim)
                next_dangers = self.danger_model(next_states.flatten(0, 1)).reshape(len(next_states), -1)
            labels = bootstrap_labels(labels, next_dangers, self.config.gamma)
        return self.danger_model.loss(states, labels)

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
            return self._predict(observation, state, episode_start, deterministic)

    def _predict(
        self, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        states, single = flatten_observations(observation, self.obs_shape, "predict")
        previous = None if state is None else self._check_plans(state, len(states))
        restart = np.zeros(len(states), bool) if episode_start is None else np.asarray(episode_start, bool).reshape(-1)
        if restart.shape != (len(states),):
            raise ValueError(
                f"predict: episode_start must hold one bool per observation ({len(states)}), got {restart.shape}"
            )
        if previous is not None and restart.any():  # plan the restarting rows from scratch, the others warm
            actions = np.empty((len(states), *self.actions.shape), self.actions.dtype)
            plans = np.empty((len(states), self.planner.plan_length, *self.actions.shape), self.actions.dtype)
            for rows, given in ((restart, None), (~restart, previous)):
                if rows.any():
                    actions[rows], plans[rows] = self._predict_rows(
                        states[rows], None if given is None else given[rows], deterministic
                    )
        else:
            actions, plans = self._predict_rows(states, previous, deterministic)
        user = self.actions.to_user(actions)
        return (user[0] if single else user), plans

    def _predict_rows(
        self, states: np.ndarray, previous: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        if not deterministic:
            return self._decide(states, previous, self.predict_rng, deterministic=False)
        # each row's samples are seeded by its own observation and plan: a batch decides as one-by-one calls
        rng = RowGenerators(
            [
                np.random.default_rng(
                    [self._decision_key, zlib.crc32(row.tobytes()), zlib.crc32(b"" if plan is None else plan.tobytes())]
                )
                for row, plan in zip(states, [None] * len(states) if previous is None else previous)
            ]
        )
        return self._decide(states, previous, rng, deterministic=True)

    def _decide(
        self, states: np.ndarray, previous: np.ndarray | None, rng: Random, deterministic: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        """The one path from states to actions: plan, then (unless deterministic) explore epsilon-greedily.

        states: (batch, obs_dim) float32; previous: a batch of plans or None -> internal actions
        (batch, *action_shape), plans (batch, plan_length, *action_shape). The plan is kept even when a
        random action is taken.
        """
        actions, plans = self.planner.plan(self._planning_models(), states, rng, previous)
        if not deterministic:
            assert isinstance(rng, np.random.Generator)  # exploring draws from one generator
            explore = rng.random(len(actions)) < self.epsilon
            random = self.actions.random(rng, len(actions))
            actions = np.where(explore.reshape(-1, *([1] * (actions.ndim - 1))), random, actions)
        return actions.astype(self.actions.dtype), plans

    def _planning_models(self) -> Snapshot:
        """The NumPy snapshot planners roll out, made once per training of the models."""
        if self._snapshot is None:
            # predicted states are clipped to the data's range only where it is measured (normalize)
            self._snapshot = snapshot(
                self.transition_model, self.danger_model, clip=self.config.normalize, reward=self.reward_model
            )
        return self._snapshot

    def _check(self, observations: np.ndarray, where: str) -> np.ndarray:
        """Observations as a float32 (batch, obs_dim) copy; a wrong shape or a NaN raises a ValueError."""
        return flatten_observations(observations, self.obs_shape, where)[0]

    def _check_plans(self, state: Any, batch: int) -> np.ndarray:
        plans = np.asarray(state)
        expected = (batch, self.planner.plan_length, *self.actions.shape)
        if self.actions.continuous:
            valid = plans.shape == expected and np.issubdtype(plans.dtype, np.floating)
            valid = valid and bool(np.all(np.abs(plans) <= 1.0))  # NaN fails too
            allowed = "floats in [-1, 1]"
        else:
            valid = plans.shape == expected and np.issubdtype(plans.dtype, np.integer)
            valid = valid and plans.min(initial=0) >= 0 and plans.max(initial=0) < self.actions.n_candidates
            allowed = f"integers in [0, {self.actions.n_candidates})"
        if not valid:
            raise ValueError(
                f"predict: state must be the plans returned by the previous call: {allowed} "
                f"of shape {expected}, got {plans.dtype} of shape {plans.shape}"
            )
        return plans.astype(self.actions.dtype)

    def danger(self, states: np.ndarray) -> np.ndarray:
        """The learned danger map: (n, *obs_shape) -> (n,) float32 in [0, 1] (or one state -> a float)."""
        batch, single = flatten_observations(states, self.obs_shape, "danger")
        with torch.inference_mode(), limit_blas(self.torch_threads):
            values = self.danger_model(torch.from_numpy(batch)).numpy()
        return values[0] if single else values

    def planned_dangers(self, states: np.ndarray) -> np.ndarray:
        """What the planner foresees after each candidate first action: (n, *obs_shape) or one observation
        -> (n, n_candidates) (one row for one observation).

        For each candidate action, the danger of its closed-loop rollout over the plan horizon (that
        action, then the one-step rule at every predicted state: the planner's greedy continuation),
        scored as the planner scores (``plan_score``, ``plan_discount``): the worst discounted danger, or
        the mean. With the one-step planner it is the danger of the predicted next state. The planner
        also weighs random and warm-started sequences, so its action is usually, not always, the lowest.
        """
        batch, models, c = self._check(states, "planned_dangers"), self._planning_models(), self.config
        with limit_blas(self.torch_threads):
            if self.planner.plan_length == 1:  # the paper's rule (works without hidden layers: no rollout)
                return (1.0 / (1.0 + np.exp(-one_step(models, batch)[1].T))).astype(np.float32)
            sequences = greedy_continuations(models, batch, self.planner.plan_length)
            scores = sequence_scores(models, batch, sequences, c.plan_score, c.plan_discount)
        return (np.exp(scores) if c.plan_score == "max" else scores).astype(np.float32)

    def predict_rewards(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """The reward model's r(s, a, s') (objective='reward' only): states and next_states (n, *obs_shape),
        actions (n, *action_shape) in the env's units -> (n,) float32 predicted rewards."""
        if self.reward_model is None:
            raise ValueError("predict_rewards: this agent has no reward model (it needs objective='reward')")
        before, after = self._check(states, "predict_rewards"), self._check(next_states, "predict_rewards")
        internal = self.actions.from_user(np.asarray(actions))
        if not len(before) == len(after) == len(internal):
            raise ValueError(
                f"predict_rewards: one action and next state per state, got {len(before)} states, "
                f"{len(internal)} actions and {len(after)} next states"
            )
        with torch.inference_mode(), limit_blas(self.torch_threads):
            inputs = torch.from_numpy(np.ascontiguousarray(internal))
            return self.reward_model(torch.from_numpy(before), inputs, torch.from_numpy(after)).numpy()

    def predict_next_states(self, states: np.ndarray) -> np.ndarray:
        """The transition model's prediction for every candidate action (every action of a discrete
        space; for a box, no push and a full push either way along each axis):
        (n, *obs_shape) -> (n_candidates, n, obs_dim)."""
        batch = self._check(states, "predict_next_states")
        with torch.inference_mode():
            return self.transition_model.predict_all(torch.from_numpy(batch)).numpy()

    def set_log_dir(self, log_dir: str | Path | None) -> None:
        """Write ``progress.csv`` (appending to one that exists) and TensorBoard events to ``log_dir`` from now on."""
        self.logger.flush()
        self.logger = EpisodeLogger(log_dir)

    def get_env(self) -> gym.Env | None:
        return self.env

    def set_env(self, env: str | gym.Env) -> None:
        """Learn in ``env`` from now on; its spaces must match the agent's."""
        env = make_env(env)
        if env.observation_space.shape != self.observation_space.shape or env.action_space != self.action_space:
            raise ValueError(
                f"the env's spaces {env.observation_space}, {env.action_space} do not match the agent's "
                f"{self.observation_space}, {self.action_space}"
            )
        self.env, self._obs, self._env_seeded = env, None, False
        self.env_id = self.env_id or getattr(env.spec, "id", None)

    def state_dict(self) -> tuple[dict[str, dict[str, torch.Tensor]], dict[str, Any]]:
        """What a saved agent holds: tensors by group and JSON-ready metadata.

        ``weights``: the models (normalizer statistics included); ``memory``: replay buffer, danger
        memory, optimizer moments and the torch generator. The metadata holds counters, NumPy generators
        and optimizer step counts. An episode in progress is not included: learning after a load starts
        a new one.
        """
        tensors = {
            "weights": {
                **_prefixed("transition", self.transition_model.state_dict()),
                **_prefixed("danger", self.danger_model.state_dict()),
            },
            "memory": {
                **_prefixed("replay", self.replay.state_dict()),
                **_prefixed("danger_dangerous", self.danger_memory.dangerous.state_dict()),
                **_prefixed("danger_safe", self.danger_memory.safe.state_dict()),
                **_prefixed("transition_optimizer", _optimizer_tensors(self.transition_optimizer)),
                **_prefixed("danger_optimizer", _optimizer_tensors(self.danger_optimizer)),
                "torch_rng": self.torch_rng.get_state(),
            },
        }
        if self.reward_model is not None and self.reward_optimizer is not None:
            tensors["weights"].update(_prefixed("reward", self.reward_model.state_dict()))
            tensors["memory"].update(_prefixed("reward_optimizer", _optimizer_tensors(self.reward_optimizer)))
        meta: dict[str, Any] = {
            "seed": self.seed,
            "num_timesteps": self.num_timesteps,
            "episodes": self.episodes,
            "failures": self.failures,
            "numpy_rng": self.rng.bit_generator.state,
            "predict_rng": self.predict_rng.bit_generator.state,
            "optimizer_steps": {
                "transition": _optimizer_steps(self.transition_optimizer),
                "danger": _optimizer_steps(self.danger_optimizer),
            },
        }
        if self.reward_optimizer is not None:
            meta["optimizer_steps"]["reward"] = _optimizer_steps(self.reward_optimizer)
        return tensors, meta

    def load_state_dict(self, tensors: dict[str, dict[str, torch.Tensor]], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`, strict: a missing, extra or misshapen entry raises.

        Weights that do not fit raise a RuntimeError; anything else wrong a KeyError or ValueError.
        """
        weights, memory = tensors["weights"], tensors["memory"]
        self.transition_model.load_state_dict(_unprefixed(weights, "transition"), strict=True)
        self.danger_model.load_state_dict(_unprefixed(weights, "danger"), strict=True)
        if self.reward_model is not None and self.reward_optimizer is not None:
            self.reward_model.load_state_dict(_unprefixed(weights, "reward"), strict=True)
        elif _unprefixed(weights, "reward"):
            raise ValueError("the weights hold a reward model but the config's objective is 'survival'")
        self.replay.load_state_dict(_unprefixed(memory, "replay"))
        self.danger_memory.dangerous.load_state_dict(_unprefixed(memory, "danger_dangerous"))
        self.danger_memory.safe.load_state_dict(_unprefixed(memory, "danger_safe"))
        steps = meta["optimizer_steps"]
        _load_optimizer(self.transition_optimizer, _unprefixed(memory, "transition_optimizer"), steps["transition"])
        _load_optimizer(self.danger_optimizer, _unprefixed(memory, "danger_optimizer"), steps["danger"])
        if self.reward_optimizer is not None:
            _load_optimizer(self.reward_optimizer, _unprefixed(memory, "reward_optimizer"), steps.get("reward", {}))
        self.torch_rng.set_state(memory["torch_rng"])
        self.rng.bit_generator.state = meta["numpy_rng"]
        self.predict_rng.bit_generator.state = meta["predict_rng"]
        self.num_timesteps, self.episodes, self.failures = (
            int(meta[k]) for k in ("num_timesteps", "episodes", "failures")
        )
        self._snapshot = None

    def save(self, path: str | Path) -> Path:
        """Write the agent to the folder ``path``: weights and memories as safetensors, the rest as JSON."""
        from survive.serialization import save_agent

        return save_agent(self, Path(path))

    @classmethod
    def load(cls, path: str | Path, env: str | gym.Env | None = None, open_env: bool = True) -> Survive:
        """Read an agent written by :meth:`save`; ``env`` defaults to a new env of the saved id (none with
        ``open_env=False``: an agent that only predicts, or learns from others' episodes)."""
        from survive.serialization import load_agent

        return load_agent(cls, Path(path), env, open_env)


def _step_locals(
    next_state: np.ndarray, action: np.ndarray, reward: Any, terminated: bool, truncated: bool, info: dict
) -> dict[str, Any]:
    """What a callback sees after a step (documented in :mod:`survive.callbacks`)."""
    return {
        "new_obs": next_state[None],
        "actions": action,
        "rewards": np.array([float(reward)]),
        "dones": np.array([terminated or truncated]),
        "terminated": np.array([terminated]),
        "truncated": np.array([truncated]),
        "infos": [info],
    }


def _fit(optimizer: torch.optim.Optimizer, steps: int, loss_fn: Any) -> float:
    """``steps`` gradient steps on fresh minibatches; returns the mean loss."""
    total = 0.0
    for _ in range(steps):
        loss = loss_fn()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.item()
    return total / steps


def _prefixed(group: str, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {f"{group}.{key}": tensor for key, tensor in tensors.items()}


def _unprefixed(tensors: dict[str, torch.Tensor], group: str) -> dict[str, torch.Tensor]:
    start = group + "."
    return {k[len(start) :]: v for k, v in tensors.items() if k.startswith(start)}


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """Adam's moment estimates by parameter index: {"3.exp_avg": tensor, ...}."""
    return {
        f"{index}.{name}": value
        for index, state in optimizer.state_dict()["state"].items()
        for name, value in state.items()
        if name != "step"
    }


def _optimizer_steps(optimizer: torch.optim.Optimizer) -> dict[str, float]:
    return {str(i): float(s["step"]) for i, s in optimizer.state_dict()["state"].items() if "step" in s}


def _load_optimizer(
    optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], steps: dict[str, float]
) -> None:
    if not tensors:
        return
    state_dict = optimizer.state_dict()
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    for position, entry in state.items():
        entry["step"] = torch.tensor(float(steps[str(position)]))
    state_dict["state"] = state
    optimizer.load_state_dict(state_dict)
