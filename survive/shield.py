"""A danger shield for any agent: Survive's models, learned from the agent's own experience, veto its
dangerous actions.

:class:`SurviveShield` is a ``gymnasium.Wrapper``, so it goes wherever an env goes: around the env an SB3
agent trains in (``PPO("MlpPolicy", SurviveShield(env))``), or around the env it is deployed in. At each
step it asks Survive's models how dangerous the agent's action is, looking ahead
(:func:`survive.planning.lookahead_scores`: the predicted next state's danger, then the paper's
one-step rule followed from it through the models for ``horizon`` steps), and when that exceeds
``threshold`` it sends the least dangerous candidate action to the env instead (every action of a
discrete space; no push and the full pushes of a box, :mod:`survive.actions`). With ``learning`` on,
every episode that passes through teaches the models (:meth:`survive.Survive.observe_episode`): the
transitions as taken, and the danger labels of the episodes that failed, so the shield knows nothing at
first and grows with the agent's experience. :class:`DangerShield` is the shield itself, without an env;
:class:`ShieldedPolicy` puts one between any ``predict`` and its caller.

The agent learns from what the env returns for the action that was sent, not the one it proposed (SB3
stores its own). Safe-RL calls this a post-posed shield (Alshiekh et al., 2018); ``info["shield"]`` says
at each step whether the action was replaced, by what, and the dangers foreseen.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from survive.agent import Survive
from survive.config import SurviveConfig
from survive.envs import flatten_observations
from survive.failure import EpisodeEnd
from survive.planning import TIE_TOLERANCE, lookahead_scores
from survive.threads import limit_blas

SHIELD_JSON = "shield.json"
DEFAULT_THRESHOLD, DEFAULT_PENALTY = 0.5, 1.0
"""The shield's defaults (untuned): a foreseen danger above 0.5 is vetoed, and the veto costs the agent 1."""

ALONE_FIRST_ABOVE = 8
"""Above this many candidate actions a screen looks at the proposal alone before the candidates: most proposals
are safe, and the look-aheads of many candidates cost more than one of the proposal; with few candidates one
batch of all costs about what one does (benchmarks/README.md, "The danger shield", has the latencies)."""

SHIELD_CONFIG = SurviveConfig(gradient_steps_per_env_step=1.0)
"""The shield's default models: Survive's defaults, trained one gradient step per env step (at most the
default 200 per episode), so that an agent's many short early episodes do not cost 400 steps each."""


class DangerShield:
    """The shield without an env: Survive's models, the screening of an action, and the episodes it learns from.

    Args:
        observation_space, action_space: the env's (Box observations; Discrete or bounded Box actions).
        threshold: the foreseen danger in [0, 1] above which an action is replaced. Labels are
            ``gamma ** (steps to the failure)`` (0.95 by default), so 0.5 vetoes what the models expect
            to fail within about 13 steps even when the one-step rule steers from there on.
        config: Survive's models and their training (:data:`SHIELD_CONFIG` when omitted); its
            ``plan_score`` and ``plan_discount`` set how the look-ahead is scored.
        seed: seeds the models' weights and minibatches.
        learning: train the models on the episodes that pass through (off: a deployed, fixed shield).
        horizon: steps looked ahead; the config's ``plan_horizon`` when omitted, 1 for the one-step rule.
        penalty: subtracted from the reward the agent is given for a step whose action was replaced, so
            that it learns not to propose what the shield vetoes: without it, a learner whose dangerous
            proposals never fail learns nothing about them (benchmarks/README.md has PPO through a shield
            with and without it). In the env's reward units: 1 is a step of CartPole's or the MuJoCo
            tasks' alive bonus. The env's own reward is what the shield learns from, and
            ``info["shield"]["reward"]``; a Monitor outside the shield (SB3 adds one around a plain
            env) records the penalized one, one inside it (``make_vec_env``'s) the env's.
        streams: how many envs step side by side through it (a vectorized env's ``num_envs``); their
            episodes are kept apart, and all of them teach the same models.
        **overrides: config fields to change, as :class:`survive.Survive` takes them: what a failure is
            (``failure="info:crashed"``, ``failure_event=...``), the models' sizes, ...

    A trained or loaded Survive agent can be the shield's models: :meth:`from_agent`.

    Counters: ``steps`` (through the shield), ``interventions`` (actions replaced there) and
    ``failures`` (the failed episodes it learned from, by the config's failure predicate; a shield that
    does not learn counts none). All three are saved with it.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        threshold: float = DEFAULT_THRESHOLD,
        config: SurviveConfig | None = None,
        seed: int | None = None,
        learning: bool = True,
        horizon: int | None = None,
        penalty: float = DEFAULT_PENALTY,
        streams: int = 1,
        env_id: str | None = None,
        **overrides: Any,
    ) -> None:
        config = config or SHIELD_CONFIG
        config = config.replace(**overrides) if overrides else config  # as Survive(..., failure="info:crashed")
        agent = Survive.from_spaces(observation_space, action_space, config, seed, env_id)
        self._configure(agent, threshold, learning, horizon, penalty, streams)

    @classmethod
    def from_agent(
        cls,
        agent: Survive,
        threshold: float = DEFAULT_THRESHOLD,
        learning: bool = True,
        horizon: int | None = None,
        penalty: float = DEFAULT_PENALTY,
        streams: int = 1,
    ) -> DangerShield:
        """A shield that screens with ``agent``'s models (a trained or loaded Survive agent; with ``learning``
        it goes on learning from the episodes that pass through); the other arguments are as for the class."""
        shield = cls.__new__(cls)
        shield._configure(agent, threshold, learning, horizon, penalty, streams)
        return shield

    def _configure(
        self, agent: Survive, threshold: float, learning: bool, horizon: int | None, penalty: float, streams: int
    ) -> None:
        if not 0.0 <= threshold <= 1.0:
            raise ValueError(f"threshold must be a danger in [0, 1], got {threshold!r}")
        if not np.isfinite(penalty) or penalty < 0:
            raise ValueError(f"penalty must be a finite reward >= 0 to subtract, got {penalty!r}")
        config = agent.config
        if config.objective != "survival":
            raise ValueError(
                f"a shield checks danger only, so its config's objective must be 'survival', got {config.objective!r}"
            )
        if learning and config.failure_event is not None:  # refused now, not at the first episode's end
            raise ValueError(
                f"a learning shield learns from whole episodes, which cannot bring every step's info that "
                f"failure_event={config.failure_event!r} is judged on: pass learning=False (its costs still count "
                "those events), or failure_event=None"
            )
        horizon = config.plan_horizon if horizon is None else horizon
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1 step, got {horizon!r}")
        if horizon > 1 and not config.transition_hidden:
            raise ValueError("a shield that looks ahead (horizon > 1) needs transition models with a hidden layer")
        self.threshold, self.learning, self.horizon = float(threshold), learning, int(horizon)
        self.alone_first_above = ALONE_FIRST_ABOVE
        self.penalty = float(penalty)
        self.survive = agent
        self.steps = self.interventions = 0
        self.open_streams(streams)

    def open_streams(self, streams: int) -> None:
        """Make room for ``streams`` envs stepping side by side (streams 0 to ``streams - 1``); episodes in
        progress are dropped."""
        if streams < 1:
            raise ValueError(f"streams must be >= 1 env, got {streams!r}")
        self._observations: dict[int, list[Any]] = {stream: [] for stream in range(streams)}
        self._actions: dict[int, list[Any]] = {stream: [] for stream in range(streams)}

    def add_stream(self) -> int:
        """Make room for one more env beside those stepping through already (a :class:`SurviveShield`
        sharing this shield with others); returns its stream."""
        stream = max(self._observations, default=-1) + 1
        self._observations[stream], self._actions[stream] = [], []
        return stream

    def close_stream(self, stream: int) -> None:
        """The env of ``stream`` steps through no more; its episode in progress is dropped."""
        self._observations.pop(stream, None)
        self._actions.pop(stream, None)

    @property
    def streams(self) -> int:
        return len(self._observations)

    def check_spaces(self, observation_space: gym.Space, action_space: gym.Space, where: str) -> None:
        """Raise a ValueError unless these are the spaces the shield's models were built for."""
        mine = self.survive.observation_space, self.survive.action_space
        if observation_space.shape != mine[0].shape or action_space != mine[1]:
            raise ValueError(
                f"{where}: the shield was built for {mine[0]} and {mine[1]}, the env has {observation_space} "
                f"and {action_space}"
            )

    @property
    def failures(self) -> int:
        return self.survive.failures

    def intervene(self, obs: Any, action: Any) -> tuple[Any, dict[str, Any]]:
        """:meth:`screen`, and the replaced actions counted in ``interventions`` (what the env wrappers call)."""
        sent, report = self.screen(obs, action)
        self.interventions += int(report["replaced"])
        return sent, report

    def screen(self, obs: Any, action: Any) -> tuple[Any, dict[str, Any]]:
        """What to send for ``action``, proposed at ``obs`` (env units), and why: {"replaced": bool,
        "action": what to send, "danger": the proposal's foreseen danger, "danger_sent": the sent one's}
        (the dangers are floats). What to send is of one type whether kept or replaced: an ``int`` for a
        discrete space, a NumPy array (a copy of the proposal, or the replacement in the space's dtype) for a box.

        With more candidate actions than ``alone_first_above`` (:data:`ALONE_FIRST_ABOVE`), the proposal
        is looked at alone first, and the candidates only when it is vetoed: most proposals are safe, and
        for those the 27 look-aheads of a 3-D box need not be computed. With few, all are looked at in one
        batch, which costs about what one does."""
        agent = self.survive
        state = flatten_observations(obs, agent.obs_shape, "DangerShield.screen")[0]
        proposed = agent.actions.from_env(np.asarray(action)[None])
        models = agent.models.snapshot()
        continuous, mine = agent.actions.continuous, (0 if agent.actions.continuous else int(proposed[0]))
        # not the caller's buffer; a discrete action as the int the env takes, as a replacement is
        kept = np.array(action) if continuous else int(agent.actions.to_env(proposed)[0])
        report: dict[str, Any] = {"replaced": False, "action": kept}
        with limit_blas(agent.torch_threads):
            arrivals = models.next_states_all(state)[:, 0]  # (k, obs_dim): where each candidate leads
            # where the proposal leads: a discrete proposal is a candidate
            arrival = models.rollout(state, proposed[:, None])[0] if continuous else arrivals[mine : mine + 1]
            if agent.actions.n_candidates > self.alone_first_above:
                own = float(self._foreseen(arrival)[0])
                if own <= self.threshold:
                    report.update(danger=own, danger_sent=own)
                    return report["action"], report
                options = self._foreseen(arrivals)
                own = own if continuous else float(options[mine])  # judged in the same batch as the others
            else:
                dangers = self._foreseen(np.concatenate([arrival, arrivals]) if continuous else arrivals)
                options = dangers[1:] if continuous else dangers
                own = float(dangers[0] if continuous else dangers[mine])
        report.update(danger=own, danger_sent=own)
        best = int(np.argmin(options))
        if own > self.threshold and options[best] < own - TIE_TOLERANCE:  # float noise is no better action
            sent = agent.actions.to_env(agent.actions.candidates[best : best + 1])[0]
            report.update(replaced=True, action=sent if continuous else int(sent), danger_sent=float(options[best]))
        return report["action"], report

    def dangers(self, obs: Any) -> np.ndarray:
        """Each candidate action's foreseen danger at ``obs`` (env units): (n_candidates,) in [0, 1], as
        :meth:`screen` judges them; for a batch of observations (k, *obs_shape), (k, n_candidates)."""
        agent = self.survive
        states, single = flatten_observations(obs, agent.obs_shape, "DangerShield.dangers")
        with limit_blas(agent.torch_threads):
            arrivals = agent.models.snapshot().next_states_all(states)  # (n_candidates, k, obs_dim)
            dangers = self._foreseen(arrivals.reshape(-1, arrivals.shape[-1])).reshape(arrivals.shape[:2]).T
        return dangers[0] if single else dangers

    def action_masks(self, obs: Any, legal: np.ndarray | None = None) -> np.ndarray:
        """Which discrete actions the shield lets through at ``obs``: (n,) bool, True where the foreseen danger
        is at most the threshold; where none is, the least dangerous (a masking agent, sb3-contrib's
        MaskablePPO, needs one). A masking agent then never proposes what the shield would veto. For a
        batch (k, *obs_shape), (k, n), one row per observation. ``legal``: the env's own mask (same shape),
        where it has one (illegal moves): only its actions pass, and where none of them is safe enough,
        the least dangerous of them."""
        if self.survive.actions.continuous:
            raise ValueError("action masks are for Discrete action spaces; a Box action is screened (screen) instead")
        dangers = self.dangers(obs)
        rows = np.atleast_2d(dangers)
        legal_rows = np.ones(rows.shape, bool) if legal is None else np.atleast_2d(np.asarray(legal, bool))
        if legal_rows.shape != rows.shape:
            raise ValueError(f"the env's action mask has shape {legal_rows.shape}; expected {rows.shape}")
        allowed = (rows <= self.threshold) & legal_rows
        none = ~allowed.any(axis=1)
        none_legal = ~legal_rows.any(axis=1, keepdims=True)  # an env that allows nothing: judge all its actions
        least = np.argmin(np.where(legal_rows | none_legal, rows, np.inf), axis=1)
        allowed[none, least[none]] = True
        return allowed[0] if dangers.ndim == 1 else allowed

    def cost(self, obs: Any, reward: float, terminated: bool, truncated: bool, info: dict, before: dict) -> float:
        """Safety-Gymnasium's per-step cost of a step: 1.0 where it failed, by the shield's config (an ending
        judged by ``failure``, or a ``failure_event`` inside the episode; ``before``: the previous step's
        info, or the reset's), else 0.0."""
        experience = self.survive.experience
        if terminated or truncated:
            return float(experience.is_failure(EpisodeEnd(np.asarray(obs), reward, terminated, truncated, info)))
        event = experience.is_failure_event
        return float(event is not None and event(before, reward, info))

    def _foreseen(self, arrivals: np.ndarray) -> np.ndarray:
        """The foreseen danger in [0, 1] of arriving at each state: (n, obs_dim) -> (n,)."""
        objective = self.survive.planner.objective  # the agent's plan score (plan_score, plan_discount)
        return objective.danger(lookahead_scores(self.survive.models.snapshot(), arrivals, self.horizon, objective))

    def begin(self, stream: int, obs: Any) -> None:
        """An episode starts in ``stream`` at ``obs``."""
        self._observations[stream], self._actions[stream] = [np.array(obs)], []  # copies: envs may reuse buffers

    def record(
        self, stream: int, sent: Any, obs: Any, reward: float, terminated: bool, truncated: bool, info: dict
    ) -> None:
        """A step taken in ``stream``; at an episode's end the models learn from it (when ``learning``)."""
        self.steps += 1
        if not self.learning:
            return
        if not self._observations.get(stream):
            raise RuntimeError("SurviveShield: a step before the episode's reset")
        self._observations[stream].append(np.array(obs))
        self._actions[stream].append(np.array(sent))
        if terminated or truncated:
            observations, actions = np.stack(self._observations[stream]), np.stack(self._actions[stream])
            self._observations[stream], self._actions[stream] = [], []
            self.survive.observe_episode(observations, actions, reward, terminated, truncated, info)

    def save(self, path: str | Path) -> Path:
        """Write the models (Survive's format: safetensors, JSON) and the shield's settings to the folder ``path``."""
        folder = self.survive.save(path)
        settings = {"threshold": self.threshold, "horizon": self.horizon, "penalty": self.penalty}
        settings.update(steps=self.steps, interventions=self.interventions)
        (folder / SHIELD_JSON).write_text(json.dumps(settings, indent=2) + "\n")
        return folder

    @classmethod
    def load(cls, path: str | Path, learning: bool = False, streams: int = 1) -> DangerShield:
        """The shield saved in ``path``; fixed unless ``learning``."""
        folder = Path(path)
        settings_file = folder / SHIELD_JSON
        if not settings_file.is_file():
            raise FileNotFoundError(f"{folder}: no {SHIELD_JSON} there; it is not a folder SurviveShield.save wrote")
        settings = json.loads(settings_file.read_text())
        agent = Survive.load(folder, open_env=False)
        shield = cls.from_agent(
            agent, settings["threshold"], learning, settings["horizon"], settings["penalty"], streams=streams
        )
        shield.steps, shield.interventions = int(settings["steps"]), int(settings["interventions"])
        return shield


class ShieldedEnv:
    """What the env wrappers of a shield share: adopting or building the shield, and its counters."""

    shield: DangerShield

    def _adopt(
        self,
        shield: DangerShield | None,
        settings: dict[str, Any],
        spaces: tuple[gym.Space, gym.Space],
        streams: int | None,
        where: str,
        env_id: str | None = None,
    ) -> DangerShield:
        """``shield`` checked against the env's spaces and given ``streams`` (None: its streams kept), or one
        built from ``settings`` (with ``streams``, or one)."""
        if shield is None:
            return DangerShield(*spaces, streams=streams or 1, env_id=env_id, **settings)
        if settings:
            raise TypeError(f"{where}: give a shield or its settings, not both (got {sorted(settings)})")
        shield.check_spaces(*spaces, where)  # one loaded or built for another env must fit this one
        if streams is not None:
            shield.open_streams(streams)
        return shield

    @property
    def steps(self) -> int:
        return self.shield.steps

    @property
    def interventions(self) -> int:
        return self.shield.interventions

    @property
    def failures(self) -> int:
        return self.shield.failures

    def save(self, path: str | Path) -> Path:
        return self.shield.save(path)


class SurviveShield(ShieldedEnv, gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A :class:`DangerShield` around one env: every action sent through ``step`` is screened, and replaced
    if it is too dangerous; ``info["shield"]`` says what happened (:meth:`DangerShield.screen`).

    Takes ``env`` and :class:`DangerShield`'s keywords, or ``shield``: one built or loaded already, which
    several SurviveShields may share (each env its own stream of episodes, all teaching the one shield).
    The counters and ``save`` are the shield's; its settings are ``.shield``'s.

    Its spec records what it was given, so Gymnasium makes it again from the spec (``gym.make(env.spec)``,
    the copies of a vector env, SB3's ``make_vec_env``): made from settings, each new env gets a new shield
    of those settings; given ``shield``, that shield, shared (a wrapper around this one copies the spec and
    the shield with it, as Gymnasium copies every wrapper's arguments).
    """

    def __init__(self, env: gym.Env, shield: DangerShield | None = None, **settings: Any) -> None:
        given = {"shield": shield} if shield is not None else {}
        gym.utils.RecordConstructorArgs.__init__(self, _disable_deepcopy=True, **given, **settings)
        super().__init__(env)
        spaces = (env.observation_space, env.action_space)
        env_id = getattr(env.spec, "id", None)
        self.shield = self._adopt(shield, settings, spaces, None, "SurviveShield", env_id)
        self._stream = 0 if shield is None else self.shield.add_stream()
        self._obs: Any = None
        self._info: dict[str, Any] = {}

    @classmethod
    def load(cls, path: str | Path, env: gym.Env, learning: bool = False) -> SurviveShield:
        """A shield around ``env`` with the models and settings saved in ``path`` (fixed unless ``learning``)."""
        return cls(env, DangerShield.load(path, learning))

    def screen(self, obs: Any, action: Any) -> tuple[Any, dict[str, Any]]:
        return self.shield.screen(obs, action)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._info = obs, info
        self.shield.begin(self._stream, obs)
        return obs, info

    def action_masks(self) -> np.ndarray:
        """The discrete actions the shield lets through now (:meth:`DangerShield.action_masks`): what
        sb3-contrib's MaskablePPO reads, so that it proposes only those."""
        if self._obs is None:
            raise RuntimeError("SurviveShield.action_masks: reset the env first")
        try:  # an env with a mask of its own (illegal moves, sb3-contrib's ActionMasker): both must allow
            legal = self.env.get_wrapper_attr("action_masks")()
        except AttributeError:
            legal = None
        return self.shield.action_masks(self._obs, legal)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict]:
        if self._obs is None:
            raise RuntimeError("SurviveShield.step: reset the env first")
        sent, report = self.shield.intervene(self._obs, action)
        obs, reward, terminated, truncated, info = self.env.step(sent)
        self.shield.record(self._stream, sent, obs, float(reward), terminated, truncated, info)
        cost = self.shield.cost(obs, float(reward), terminated, truncated, info, self._info)
        self._obs, self._info = (None if terminated or truncated else obs), info
        given = float(reward) - self.shield.penalty if report["replaced"] else reward
        shield = {**report, "reward": float(reward)}
        # the step's failure as Safety-Gymnasium's cost, where the env does not report one of its own
        return obs, given, terminated, truncated, {"cost": cost, **info, "shield": shield}

    def close(self) -> None:
        self.shield.close_stream(self._stream)
        super().close()


class ShieldedPolicy:
    """Anything with SB3's ``predict`` (an SB3 model, a Survive agent), its actions passed through a
    fixed shield: ``ShieldedPolicy(model, shield).predict(obs)`` for a deployment loop of your own.

    ``predict`` takes one observation or a batch, as SB3's does, and returns the shielded actions with
    the model's state; ``decisions`` counts the actions screened, ``interventions`` those replaced (the
    policy's own counters: the shield's count what passed through its env wrappers).
    """

    def __init__(self, model: Any, shield: DangerShield) -> None:
        self.model, self.shield = model, shield
        self.decisions = self.interventions = 0

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        actions, state = self.model.predict(observation, state, episode_start, deterministic)
        shape = self.shield.survive.obs_shape
        batch = np.asarray(observation).shape != shape
        rows = np.asarray(observation).reshape(-1, *shape)
        proposed = np.asarray(actions).reshape(len(rows), *np.asarray(actions).shape[1 if batch else 0 :])
        sent = []
        for obs, action in zip(rows, proposed):
            chosen, report = self.shield.screen(obs, action)
            self.decisions += 1
            self.interventions += int(report["replaced"])
            sent.append(np.asarray(chosen, dtype=np.asarray(actions).dtype).reshape(action.shape))
        out = np.stack(sent)
        return (out if batch else np.asarray(out[0])), state
