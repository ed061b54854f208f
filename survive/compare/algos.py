"""The algorithms of ``survive compare``: Survive and the real Stable-Baselines3 / sb3-contrib baselines.

Each is one :class:`AlgoSpec` entry of :data:`ALGOS`: how to build it, how to train it under the shared
recorder, and its settings per env; the harness has no code of its own for any algorithm.

Each baseline is built with the rl-baselines3-zoo hyperparameters tuned for the env when the zoo has
them (CartPole-v1 here), else with the library's defaults. The zoo's own notation is kept so that every
value can be checked against its source: ``"lin_0.001"`` is a schedule falling linearly from 0.001 to 0
over the run's ``n_timesteps``; ``n_envs`` copies of the env run in a ``make_vec_env``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from survive.compare.recorder import CurveRecorder

ZOO = "DLR-RM/rl-baselines3-zoo"

# Values written out from the zoo's hyperparams/<algo>.yml, CartPole-v1 entries (zoo master, 2024-2025).
ZOO_HYPERPARAMS: dict[str, dict[str, dict[str, Any]]] = {
    # DLR-RM/rl-baselines3-zoo, hyperparams/ppo.yml, "CartPole-v1" (marked "Tuned")
    "ppo": {
        "CartPole-v1": dict(
            n_envs=8,
            n_timesteps=100_000,
            policy="MlpPolicy",
            n_steps=32,
            batch_size=256,
            gae_lambda=0.8,
            gamma=0.98,
            n_epochs=20,
            ent_coef=0.0,
            learning_rate="lin_0.001",
            clip_range="lin_0.2",
        ),
    },
    # DLR-RM/rl-baselines3-zoo, hyperparams/dqn.yml, "CartPole-v1" (marked "Almost Tuned")
    "dqn": {
        "CartPole-v1": dict(
            n_timesteps=50_000,
            policy="MlpPolicy",
            learning_rate=2.3e-3,
            batch_size=64,
            buffer_size=100_000,
            learning_starts=1000,
            gamma=0.99,
            target_update_interval=10,
            train_freq=256,
            gradient_steps=128,
            exploration_fraction=0.16,
            exploration_final_eps=0.04,
            policy_kwargs=dict(net_arch=[256, 256]),
        ),
    },
    # DLR-RM/rl-baselines3-zoo, hyperparams/a2c.yml, "CartPole-v1"
    "a2c": {
        "CartPole-v1": dict(n_envs=8, n_timesteps=500_000, policy="MlpPolicy", ent_coef=0.0),
    },
    # DLR-RM/rl-baselines3-zoo, hyperparams/trpo.yml, "CartPole-v1" (marked "Tuned"; TRPO is sb3-contrib's)
    "trpo": {
        "CartPole-v1": dict(
            n_envs=2,
            n_timesteps=100_000,
            policy="MlpPolicy",
            n_steps=512,
            batch_size=512,
            cg_damping=1e-3,
            gae_lambda=0.98,
            gamma=0.99,
            learning_rate=1e-3,
            n_critic_updates=20,
        ),
    },
    "sac": {},
    "td3": {},
}

SURVIVE_BUDGETS: dict[str, int] = {"CartPole-v1": 20_000}
"""Survive's default training budget per env: four times the 5,000 steps its tuning solves CartPole in
(benchmarks/tuning.py), so that slow seeds still show their steps-to-solve."""

SHIELDED = "+shield"
"""The suffix of a baseline trained and evaluated through Survive's danger shield (``ppo+shield``)."""

# not constructor arguments; env_kwargs, gym.make's for the env (rl-zoo's key), from survive compare --env-kwargs
_RUN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "shield", "env_kwargs")

Builder = Callable[[str, int, dict[str, Any]], tuple[Any, Any]]
"""``build(env_id, seed, hyperparams) -> (agent, training env)``."""

Trainer = Callable[[Any, Any, "CurveRecorder", int, int], None]
"""``train(agent, training env, recorder, budget, horizon)``: train in one ``learn`` call, the recorder
called after every step, stopping once it has recorded the budget's point. ``horizon`` (>= budget) is
the run length the algorithm's schedules follow (the zoo's n_timesteps)."""


@dataclass(frozen=True)
class AlgoSpec:
    """How one algorithm of the comparison is made and trained; one entry of :data:`ALGOS` per algorithm.

    name: its name on the command line and in the results.
    library: where its implementation comes from (package name).
    build: makes the agent and its training env (:data:`Builder`).
    train: trains it, recorded (:data:`Trainer`).
    tuned: per env id, the settings tuned for that env, ``n_timesteps`` its default budget.
    untuned: the settings on any other env (``n_timesteps`` None: no default budget, --budget needed).
    action_spaces: the kinds of action space it supports: "discrete", "box".
    """

    name: str
    library: str
    build: Builder
    train: Trainer
    tuned: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    untuned: Mapping[str, Any] = field(default_factory=dict)
    action_spaces: tuple[str, ...] = ("discrete", "box")

    def hyperparams(self, env_id: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The full, JSON-ready settings of a run on ``env_id``: tuned (or untuned) ones, then ``overrides``."""
        return copy.deepcopy({**self.tuned.get(env_id, self.untuned), **(overrides or {})})

    def default_budget(self, env_id: str) -> int | None:
        """The tuned training budget (n_timesteps) for ``env_id``; None when there is none."""
        return self.hyperparams(env_id).get("n_timesteps")


def _linear(initial: float) -> Callable[[float], float]:
    """The zoo's ``lin_X``: X times SB3's progress_remaining (1 at the start, 0 at the end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _constructor_kwargs(hyperparams: dict[str, Any]) -> dict[str, Any]:
    kwargs = {}
    for key, value in hyperparams.items():
        if key in _RUN_KEYS or key == "source":
            continue
        if isinstance(value, str) and value.startswith("lin_"):
            value = _linear(float(value[len("lin_") :]))
        kwargs[key] = value
    return kwargs


def _build_sb3(algo_class_path: str) -> Builder:
    def build(env_id: str, seed: int, hyperparams: dict[str, Any]) -> tuple[Any, Any]:
        import importlib

        from stable_baselines3.common.env_util import make_vec_env

        if hyperparams.get("normalize"):
            raise ValueError(f"{env_id}: VecNormalize (zoo 'normalize') is not supported by survive compare")
        module, name = algo_class_path.rsplit(".", 1)
        algo_class = getattr(importlib.import_module(module), name)
        # copies seeded seed, seed + 1, ...; make_vec_env's Monitor puts each finished episode in its info
        n_envs, env_kwargs = int(hyperparams.get("n_envs", 1)), hyperparams.get("env_kwargs")
        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
        policy = hyperparams.get("policy", "MlpPolicy")
        agent = algo_class(policy, env, seed=seed, device="cpu", verbose=0, **_constructor_kwargs(hyperparams))
        return agent, env

    return build


def _train_sb3(agent: Any, env: Any, recorder: CurveRecorder, budget: int, horizon: int) -> None:
    """One ``learn(horizon)`` call stopped at ``budget``: schedules follow the zoo's full run length, so
    a capped run is the first ``budget`` steps of the zoo's run, not a compressed copy of it."""
    from stable_baselines3.common.callbacks import BaseCallback

    from survive.compare.recorder import recording_callback

    agent.learn(horizon, callback=recording_callback(BaseCallback, recorder))


def _sb3(name: str, library: str, algo_class_path: str, action_spaces: tuple[str, ...]) -> AlgoSpec:
    """A baseline with the zoo's values for the envs the zoo tunes, the library's defaults elsewhere."""
    source = f"{ZOO}, hyperparams/{name}.yml"
    tuned = {env_id: {**zoo, "source": f"{source}, {env_id}"} for env_id, zoo in ZOO_HYPERPARAMS[name].items()}
    untuned = {"policy": "MlpPolicy", "n_envs": 1, "n_timesteps": None, "source": f"{library} defaults"}
    return AlgoSpec(name, library, _build_sb3(algo_class_path), _train_sb3, tuned, untuned, action_spaces)


def _shielded(base: AlgoSpec) -> AlgoSpec:
    """``base`` trained and evaluated through a :class:`survive.vec_shield.VecSurviveShield` (its default
    settings, seeded by the run's seed): the same hyperparameters, a danger shield learning beside it."""

    def build(env_id: str, seed: int, hyperparams: dict[str, Any]) -> tuple[Any, Any]:
        from survive.vec_shield import VecSurviveShield

        agent, env = base.build(env_id, seed, hyperparams)
        shielded = VecSurviveShield(env, seed=seed, **hyperparams.get("shield", {}))
        agent.set_env(shielded)
        return agent, shielded

    def train(agent: Any, env: Any, recorder: CurveRecorder, budget: int, horizon: int) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        from survive.compare.recorder import recording_callback
        from survive.shield import ShieldedPolicy

        evaluated = ShieldedPolicy(agent, env.shield)  # deployed as trained: through the shield
        agent.learn(horizon, callback=recording_callback(BaseCallback, recorder, evaluated))

    # DangerShield's defaults (a test holds them equal), written out so that importing the harness does
    # not import PyTorch, and recorded with every run
    shield = {"shield": {"threshold": 0.5, "penalty": 1.0}}
    tuned = {env_id: {**settings, **shield} for env_id, settings in base.tuned.items()}
    untuned = {**base.untuned, **shield}
    return AlgoSpec(f"{base.name}{SHIELDED}", base.library, build, train, tuned, untuned, base.action_spaces)


def _build_survive(env_id: str, seed: int, hyperparams: dict[str, Any]) -> tuple[Any, Any]:
    import gymnasium as gym
    from gymnasium.wrappers import RecordEpisodeStatistics

    from survive import Survive, SurviveConfig

    # a finished episode's info gets info["episode"] = {"r", "l", "t"}, as SB3's Monitor writes it
    env = RecordEpisodeStatistics(gym.make(env_id, **hyperparams.get("env_kwargs", {})), buffer_length=1)
    agent = Survive(env, config=SurviveConfig.from_dict(hyperparams["config"]), seed=seed)
    return agent, env


def _train_survive(agent: Any, env: Any, recorder: CurveRecorder, budget: int, horizon: int) -> None:
    """One ``learn(budget)`` call (Survive has no schedule that follows the run length)."""
    from survive.callbacks import BaseCallback
    from survive.compare.recorder import recording_callback

    agent.learn(budget, callback=recording_callback(BaseCallback, recorder))


def _survive(name: str, config: dict[str, Any]) -> AlgoSpec:
    """Survive with these SurviveConfig fields (a comparison's own config replaces them, as an override)."""
    tuned = {env_id: {"config": dict(config), "n_timesteps": steps} for env_id, steps in SURVIVE_BUDGETS.items()}
    untuned = {"config": dict(config), "n_timesteps": None}
    return AlgoSpec(name, "survive", _build_survive, _train_survive, tuned, untuned)


SURVIVE = _survive("survive", {})
"""Survive; its ``config`` (SurviveConfig fields as a dict, {} for the defaults) comes as an override."""

REWARD_AWARE = "survive+reward"
"""Survive with the reward-aware objective: the comparison's Survive config with ``objective="reward"``."""

SURVIVE_REWARD = _survive(REWARD_AWARE, {"objective": "reward"})

ALGOS: dict[str, AlgoSpec] = {
    spec.name: spec
    for spec in (
        SURVIVE,
        SURVIVE_REWARD,
        _sb3("ppo", "stable-baselines3", "stable_baselines3.PPO", ("discrete", "box")),
        _sb3("dqn", "stable-baselines3", "stable_baselines3.DQN", ("discrete",)),
        _sb3("a2c", "stable-baselines3", "stable_baselines3.A2C", ("discrete", "box")),
        _sb3("trpo", "sb3-contrib", "sb3_contrib.TRPO", ("discrete", "box")),
        # continuous actions only; the zoo tunes neither for the v5 MuJoCo tasks (its Hopper-v3 entry is
        # the defaults with 1e6 steps and learning_starts=10000), so they run with SB3's defaults
        _sb3("sac", "stable-baselines3", "stable_baselines3.SAC", ("box",)),
        _sb3("td3", "stable-baselines3", "stable_baselines3.TD3", ("box",)),
    )
}
ALGOS.update({f"{name}{SHIELDED}": _shielded(ALGOS[name]) for name in ("ppo", "dqn", "a2c", "trpo", "sac", "td3")})
"""Each baseline also with Survive's danger shield (``<name>+shield``, survive.vec_shield)."""

DEFAULT_ALGOS = {"discrete": "survive,ppo,dqn,a2c,trpo", "box": "survive,ppo,sac,td3"}
"""``survive compare --algos auto``: the paper's baselines for discrete actions, SB3's continuous-control
algorithms for box actions."""


def action_kind(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> str:
    """ "discrete" or "box": the kind of the env's action space (the env is made once to read it)."""
    import gymnasium as gym

    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        return "box" if isinstance(env.action_space, gym.spaces.Box) else "discrete"
    finally:
        env.close()


def check_supported(algos: list[AlgoSpec], kind: str, env_id: str) -> None:
    """Raise a ValueError naming the algorithms that cannot act in ``env_id``'s action space."""
    unsupported = [spec.name for spec in algos if kind not in spec.action_spaces]
    if unsupported:
        fitting = [name for name, spec in ALGOS.items() if kind in spec.action_spaces]
        raise ValueError(
            f"{', '.join(unsupported)} cannot act in {env_id}'s {kind} action space; choose from {', '.join(fitting)}"
        )


def parse_algos(text: str) -> list[AlgoSpec]:
    """``"survive,ppo"`` -> their specs, in the order given; an unknown name raises a ValueError."""
    names = [name.strip().lower() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in ALGOS]
    if not names or unknown:
        raise ValueError(f"unknown algorithm(s) {unknown or [text]}; choose from {', '.join(ALGOS)}")
    return [ALGOS[name] for name in dict.fromkeys(names)]
