"""The algorithms of ``survive compare``: Survive and the real Stable-Baselines3 / sb3-contrib baselines.

Each baseline is built with the rl-baselines3-zoo hyperparameters tuned for the env when the zoo has
them (CartPole-v1 here), else with the library's defaults. The zoo's own notation is kept so that every
value can be checked against its source: ``"lin_0.001"`` is a schedule falling linearly from 0.001 to 0
over the run's ``n_timesteps``; ``n_envs`` copies of the env run in a ``make_vec_env``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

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
}

SURVIVE_BUDGETS: dict[str, int] = {"CartPole-v1": 20_000}
"""Survive's default training budget per env: four times the 5,000 steps its tuning solves CartPole in
(benchmarks/tuning.py), so that slow seeds still show their steps-to-solve."""

_RUN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize")  # zoo keys that are not constructor arguments


@dataclass(frozen=True)
class AlgoSpec:
    """How one algorithm of the comparison is made.

    name: its name on the command line and in the results.
    library: where its implementation comes from (package name).
    build: ``build(env_id, seed, hyperparams) -> (agent, training env)``.
    """

    name: str
    library: str
    build: Callable[[str, int, dict[str, Any]], tuple[Any, Any]]

    def hyperparams(self, env_id: str, survive_config: dict[str, Any] | None = None) -> dict[str, Any]:
        """The full, JSON-ready settings of a run on ``env_id`` (zoo values or library defaults)."""
        if self.name == "survive":
            return {"config": dict(survive_config or {}), "n_timesteps": SURVIVE_BUDGETS.get(env_id)}
        zoo = ZOO_HYPERPARAMS[self.name].get(env_id)
        if zoo is None:
            return {"policy": "MlpPolicy", "n_envs": 1, "n_timesteps": None, "source": f"{self.library} defaults"}
        return {**zoo, "source": f"{ZOO}, hyperparams/{self.name}.yml, {env_id}"}

    def default_budget(self, env_id: str) -> int | None:
        """The zoo's training budget (n_timesteps) for ``env_id``, or Survive's; None when there is none."""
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


def _build_sb3(algo_class_path: str) -> Callable[[str, int, dict[str, Any]], tuple[Any, Any]]:
    def build(env_id: str, seed: int, hyperparams: dict[str, Any]) -> tuple[Any, Any]:
        import importlib

        from stable_baselines3.common.env_util import make_vec_env

        if hyperparams.get("normalize"):
            raise ValueError(f"{env_id}: VecNormalize (zoo 'normalize') is not supported by survive compare")
        module, name = algo_class_path.rsplit(".", 1)
        algo_class = getattr(importlib.import_module(module), name)
        # copies seeded seed, seed + 1, ...; make_vec_env's Monitor puts each finished episode in its info
        env = make_vec_env(env_id, n_envs=int(hyperparams.get("n_envs", 1)), seed=seed)
        policy = hyperparams.get("policy", "MlpPolicy")
        agent = algo_class(policy, env, seed=seed, device="cpu", verbose=0, **_constructor_kwargs(hyperparams))
        return agent, env

    return build


def _build_survive(env_id: str, seed: int, hyperparams: dict[str, Any]) -> tuple[Any, Any]:
    import gymnasium as gym
    from gymnasium.wrappers import RecordEpisodeStatistics

    from survive import Survive, SurviveConfig

    env = RecordEpisodeStatistics(gym.make(env_id), buffer_length=1)
    agent = Survive(env, config=SurviveConfig.from_dict(hyperparams["config"]), seed=seed)
    return agent, env


ALGOS: dict[str, AlgoSpec] = {
    spec.name: spec
    for spec in (
        AlgoSpec("survive", "survive", _build_survive),
        AlgoSpec("ppo", "stable-baselines3", _build_sb3("stable_baselines3.PPO")),
        AlgoSpec("dqn", "stable-baselines3", _build_sb3("stable_baselines3.DQN")),
        AlgoSpec("a2c", "stable-baselines3", _build_sb3("stable_baselines3.A2C")),
        AlgoSpec("trpo", "sb3-contrib", _build_sb3("sb3_contrib.TRPO")),
    )
}


def parse_algos(text: str) -> list[AlgoSpec]:
    """``"survive,ppo"`` -> their specs, in the order given; an unknown name raises a ValueError."""
    names = [name.strip().lower() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in ALGOS]
    if not names or unknown:
        raise ValueError(f"unknown algorithm(s) {unknown or [text]}; choose from {', '.join(ALGOS)}")
    return [ALGOS[name] for name in dict.fromkeys(names)]
