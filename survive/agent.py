"""The Survive agent (paper Algorithm 1) behind Stable-Baselines3's API."""

from __future__ import annotations

import numbers
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from survive.buffers import DangerMemory, ReplayBuffer
from survive.callbacks import BaseCallback, as_callback
from survive.config import SurviveConfig
from survive.envs import check_observations, check_spaces, make_env
from survive.labels import bootstrap_labels, danger_labels
from survive.logger import EpisodeLogger
from survive.models import DangerModel, TransitionModel
from survive.models.snapshot import ModelSnapshot
from survive.planning import least_dangerous_actions


class Survive:
    """Model-based survival: learn where failure lies, then steer away from it.

    Args:
        env: an env id such as ``"CartPole-v1"`` or a ``gymnasium.Env`` (flat Box observations,
            Discrete actions). May be None only when loading an agent to predict with.
        config: hyperparameters; ``SurviveConfig()`` when omitted.
        seed: seeds the models' initial weights, minibatches, exploration and the env's first reset.
        log_dir: where ``progress.csv`` (and TensorBoard events, when installed) are written.
        verbose: 1 prints a line per episode.
        **overrides: config fields to change, e.g. ``Survive("CartPole-v1", reverse_horizon=15)``.
    """

    def __init__(
        self,
        env: str | gym.Env | None,
        config: SurviveConfig | None = None,
        seed: int | None = None,
        log_dir: str | Path | None = None,
        verbose: int = 0,
        **overrides: Any,
    ) -> None:
        config = config or SurviveConfig()
        self.config = config.replace(**overrides) if overrides else config
        self.env = make_env(env) if env is not None else None
        self.env_id = _env_id(env, self.env)
        if self.env is not None:
            self.observation_space, self.action_space = self.env.observation_space, self.env.action_space
        self.seed, self.verbose = seed, verbose
        self.logger = EpisodeLogger(log_dir)
        self.num_timesteps = self.episodes = self.failures = 0
        if self.env is not None:
            self._build()

    def _build(self) -> None:
        """Models, optimizers, memories and random generators, from the spaces and the config."""
        check_spaces(self.observation_space, self.action_space)
        config = self.config
        self.obs_dim = obs_dim = int(np.prod(self.observation_space.shape or (0,)))
        self.n_actions = int(self.action_space.n)  # type: ignore[attr-defined]  # Discrete, by check_spaces
        self.rng = np.random.default_rng(self.seed)
        self.torch_rng = torch.Generator().manual_seed(int(self.rng.integers(2**62)))
        self.transition = TransitionModel(obs_dim, self.n_actions, config.transition_hidden, self.torch_rng)
        self.danger_model = DangerModel(obs_dim, config.danger_hidden, config.danger_prior, self.torch_rng)
        self.transition_optimizer = torch.optim.Adam(self.transition.parameters(), lr=config.transition_lr)
        self.danger_optimizer = torch.optim.Adam(self.danger_model.parameters(), lr=config.danger_lr)
        self.replay = ReplayBuffer(config.buffer_size, obs_dim)
        self.danger_memory = DangerMemory(config.danger_memory_size, obs_dim)
        self._obs: np.ndarray | None = None  # the observation the next training step acts on
        self._env_seeded = False
        self._plans: np.ndarray | None = None  # the planner's last plan, warm-starting the next step
        self._episode_states: list[np.ndarray] = []
        self._losses: dict[str, float | None] = {"transition_loss": None, "danger_loss": None}
        self._snapshot: ModelSnapshot | None = None  # NumPy copy for planning, rebuilt after training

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
        if self.env is None:
            raise ValueError("this agent has no env to learn in: pass one, e.g. Survive.load(path, env=...)")
        if not isinstance(total_timesteps, numbers.Integral) or total_timesteps < 0:
            raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
        callback = as_callback(callback)
        callback.init_callback(self)
        if reset_num_timesteps or self._obs is None:
            if reset_num_timesteps:
                self.num_timesteps = 0
            self._start_episode()
        callback.on_training_start(locals())
        bar = _progress_bar(total_timesteps, progress_bar)
        start = time.perf_counter()
        for _ in range(int(total_timesteps)):
            assert self._obs is not None
            action = self._act(self._obs)  # least dangerous predicted future, epsilon-greedy
            next_obs, _, terminated, truncated, _ = self.env.step(action)
            next_obs = check_observations(next_obs, self.obs_dim, f"env.step (training step {self.num_timesteps + 1})")[
                0
            ]
            self.replay.extend(states=self._obs[None], actions=np.array([action]), next_states=next_obs[None])
            self._episode_states.append(next_obs.copy())  # an env may reuse its observation buffer
            self.num_timesteps += 1
            if terminated or truncated:
                self._end_episode(bool(terminated), time.perf_counter() - start)  # label, then train D and P
                self._start_episode()
            else:
                self._obs = next_obs
            if bar is not None:
                bar.update(1)
                bar.set_postfix(episodes=self.episodes, failures=self.failures, refresh=False)
            if not callback.on_step(locals()):
                break
        if bar is not None:
            bar.close()
        callback.on_training_end()
        return self

    def _start_episode(self) -> None:
        assert self.env is not None
        seed = None
        if not self._env_seeded:  # a new env, or one given after loading: seed it once, reproducibly
            fresh = self.num_timesteps == 0 and self.episodes == 0
            seed = self.seed if fresh else int(self.rng.integers(2**31))
            self._env_seeded = True
        obs, _ = self.env.reset(seed=seed)
        self._obs = check_observations(obs, self.obs_dim, "env.reset")[0]
        self._episode_states = [self._obs]
        self._plans = None

    def _act(self, obs: np.ndarray) -> int:
        action, self._plans = self._plan(obs[None], self._plans)  # plan even when exploring: it is kept
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        return int(action[0])

    def _plan(self, states: np.ndarray, previous: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
        c = self.config
        if self._snapshot is None:
            self._snapshot = ModelSnapshot(self.transition, self.danger_model)
        return least_dangerous_actions(
            self._snapshot,
            states,
            c.planner,
            c.plan_horizon,
            c.plan_sequences,
            self.rng,
            c.plan_persistence,
            previous if c.plan_warm_start else None,
            c.plan_score,
        )

    def _end_episode(self, terminated: bool, wall_s: float) -> None:
        """Label the finished episode's states, remember them, and train both models."""
        states = np.stack(self._episode_states)
        labels, known = danger_labels(len(states), terminated, self.config.reverse_horizon, self.config.gamma)
        if terminated and not self.config.keep_danger_memory:
            self.danger_memory.clear()  # the paper's μ: only the last failed episode
        self.danger_memory.add(states, labels, known)
        self.episodes += 1
        self.failures += int(terminated)
        self._train()
        self.logger.record(
            timesteps=self.num_timesteps,
            episode=self.episodes,
            length=len(states) - 1,
            terminated=terminated,
            failures=self.failures,
            epsilon=self.epsilon,
            wall_s=wall_s,
            **self._losses,
        )
        if self.verbose:
            print(f"episode {self.episodes}: {len(states) - 1} steps, {'failed' if terminated else 'survived'}")

    def _train(self) -> None:
        c = self.config
        self._snapshot = None
        if c.normalize:
            states, next_states = (torch.from_numpy(self.replay.view(k)) for k in ("states", "next_states"))
            self.transition.fit_normalizers(states, next_states)
            self.danger_model.normalizer.fit(states)
        if c.transition_gradient_steps:
            self._losses["transition_loss"] = _fit(
                self.transition_optimizer,
                c.transition_gradient_steps,
                lambda: self.transition.loss(**self.replay.sample(c.transition_batch_size, self.torch_rng)),
            )
        if self.danger_memory.ready and c.danger_gradient_steps:
            self._losses["danger_loss"] = _fit(
                self.danger_optimizer,
                c.danger_gradient_steps,
                lambda: self._danger_loss(*self.danger_memory.sample(c.danger_batch_size, self.torch_rng)),
            )

    def _danger_loss(self, states: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the episode labels, raised by the model's one-step backup if enabled."""
        if self.config.danger_bootstrap:
            with torch.no_grad():
                next_states = self.transition.predict_all(states)  # (n_actions, batch, obs_dim)
                next_dangers = self.danger_model(next_states.flatten(0, 1)).reshape(self.n_actions, -1)
            labels = bootstrap_labels(labels, next_dangers, self.config.gamma)
        return self.danger_model.loss(states, labels)

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The action for one observation (obs_dim,) -> () or a batch (n, obs_dim) -> (n,).

        ``deterministic=True`` always takes the planner's action; otherwise a random action replaces it
        with probability ``epsilon``. As in SB3, the returned state (here the plans, (n, plan_horizon))
        goes back in with the next observation; ``episode_start`` (n,) bool drops a finished episode's
        plan. Without it every call plans from scratch, which is only slightly weaker.
        """
        states = check_observations(observation, self.obs_dim, "predict")
        previous = None
        if state is not None:
            previous = np.array(state, dtype=np.int64).reshape(len(states), -1)
            bad_actions = previous.min(initial=0) < 0 or previous.max(initial=0) >= self.n_actions
            if previous.shape[1] != self.config.plan_horizon or bad_actions:
                raise ValueError(
                    f"predict: state must be the plans returned by the previous call, shape "
                    f"({len(states)}, {self.config.plan_horizon}), got shape {np.shape(state)}"
                )
            if episode_start is not None:
                restart = np.asarray(episode_start, dtype=bool).reshape(-1)
                previous[restart] = self.rng.integers(self.n_actions, size=previous[restart].shape)
        actions, plans = self._plan(states, previous)
        if not deterministic:
            explore = self.rng.random(len(actions)) < self.epsilon
            actions = np.where(explore, self.rng.integers(self.n_actions, size=len(actions)), actions)
        return (actions[0] if np.ndim(observation) == 1 else actions), plans

    def danger(self, states: np.ndarray) -> np.ndarray:
        """The learned danger map: (n, obs_dim) -> (n,) float32 in [0, 1] (or one state -> a float)."""
        batch = check_observations(states, self.obs_dim, "danger")
        with torch.inference_mode():
            values = self.danger_model(torch.from_numpy(batch)).numpy()
        return values[0] if np.ndim(states) == 1 else values

    def predict_next_states(self, states: np.ndarray) -> np.ndarray:
        """The transition models' prediction for every action: (n, obs_dim) -> (n_actions, n, obs_dim)."""
        batch = check_observations(states, self.obs_dim, "predict_next_states")
        with torch.inference_mode():
            return self.transition.predict_all(torch.from_numpy(batch)).numpy()

    def get_env(self) -> gym.Env | None:
        return self.env

    def save(self, path: str | Path) -> Path:
        """Write the agent to the folder ``path``: weights and memories as safetensors, the rest as JSON."""
        from survive.serialization import save_agent

        return save_agent(self, Path(path))

    @classmethod
    def load(cls, path: str | Path, env: str | gym.Env | None = None) -> Survive:
        """Read an agent written by :meth:`save`; ``env`` defaults to a new env of the saved id."""
        from survive.serialization import load_agent

        return load_agent(cls, Path(path), env)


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


def _env_id(given: str | gym.Env | None, env: gym.Env | None) -> str | None:
    if isinstance(given, str):
        return given
    spec = getattr(env, "spec", None)
    return spec.id if spec is not None else None


def _progress_bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", desc="Survive")
