"""Greedy episodes of an agent's planner in a world with the truth in place of what it learned.

    body = body_of("InvertedDoublePendulum-v5")
    world = world_for(agent, body, model="true", danger="rule")
    episodes = play(agent, "InvertedDoublePendulum-v5", world, seeds=range(300, 310))

``model``: "true" (the simulator) or "learned" (the agent's transition models); ``danger``: "rule" (the
env's termination rule, logits +/-10), "graded" (the rule's margins, linear) or "learned" (the agent's
danger map and, where it has one, its survival value). ``benchmarks/perfect_models.py`` makes the table
of every pair for a body.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from survive.diagnostics.bodies import Body
from survive.diagnostics.worlds import Combined, Counted, Judged, RuleDanger, SimulatorWorld
from survive.threads import limit_blas

if TYPE_CHECKING:
    from survive.agent import Survive

MODELS = ("true", "learned")
DANGERS = ("rule", "graded", "learned")


def world_for(agent: Survive, body: Body, model: str = "true", danger: str = "rule", value: Any = None) -> Counted:
    """The agent's world with its transitions (``model``) and its danger map (``danger``) each the truth or its
    own, counting model steps; a ValueError names the choices, and says so where the agent has learned nothing.

    ``value``: None (with ``danger="learned"`` the agent's own survival value, where it has one; else none),
    a survival value (a :class:`~survive.diagnostics.fitted_value.FittedValue`), or ``"learned"``: the
    agent's own. So each learned part can be judged alone: the rule with the agent's value, or the
    agent's danger map with a fitted value.
    """
    if model not in MODELS or danger not in DANGERS:
        raise ValueError(f"model must be one of {MODELS} and danger one of {DANGERS}, got {model!r} and {danger!r}")
    if ("learned" in (model, danger) or isinstance(value, str)) and agent.num_timesteps == 0:
        raise ValueError("a learned model, danger map or value needs a trained agent: call agent.learn(...) first")
    if isinstance(value, str):
        if value != "learned" or agent.models.value is None:
            raise ValueError(f"value {value!r}: 'learned' takes the agent's own value (survival_value=True)")
        value = agent.models.snapshot()  # its value_logits are the learned value's
    learned = agent.models.snapshot()
    if danger == "learned":
        judge: Any = learned if value is None else Combined(learned, value)
    else:
        judge = RuleDanger(body, danger == "graded", value)
    if model == "true":
        return Counted(SimulatorWorld(body, agent.actions, judge))
    return Counted(Judged(agent.models.snapshot(), judge))


@dataclass
class Episode:
    """One greedy episode: its return and length, whether it ended in a failure (else the time limit), the
    model steps the planner rolled out per decision, the wall-clock, and how many observations the
    simulator decoded with a velocity at the observation's clip (there the state set was not the env's)."""

    seed: int
    episode_return: float
    steps: int
    terminated: bool
    model_steps_per_decision: float
    seconds: float
    inexact: int

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def play(
    agent: Survive,
    env_id: str,
    world: Counted,
    seeds: Iterable[int],
    max_steps: int | None = None,
    pass_state: bool = True,
    **env_kwargs: Any,
) -> list[Episode]:
    """One deterministic episode per start seed of ``env_id`` (its time limit, or ``max_steps``), each action
    ``agent.predict_through(world, ...)``; ``pass_state``: the returned plans go back in, as a user of
    ``predict`` would pass them (False: every step planned from scratch)."""
    if max_steps is not None:
        env_kwargs["max_episode_steps"] = max_steps
    env = gym.make(env_id, **env_kwargs)
    body = _body_in(world)
    episodes = []
    for seed in seeds:
        observation, _ = env.reset(seed=int(seed))
        state, start, total, steps, ended = None, True, 0.0, 0, False
        counted_before, inexact_before, began = world.model_steps, body.inexact if body else 0, time.perf_counter()
        while not ended:
            with limit_blas(agent.torch_threads):
                action, plans = agent.predict_through(world, observation, state, np.array([start]), deterministic=True)
            state, start = (plans if pass_state else None), False
            observation, reward, terminated, truncated, _ = env.step(action)
            total, steps, ended = total + float(reward), steps + 1, bool(terminated or truncated)
        episodes.append(
            Episode(
                seed=int(seed),
                episode_return=total,
                steps=steps,
                terminated=bool(terminated),
                model_steps_per_decision=(world.model_steps - counted_before) / steps,
                seconds=time.perf_counter() - began,
                inexact=(body.inexact - inexact_before) if body else 0,
            )
        )
    env.close()
    return episodes


def _body_in(world: Counted) -> Body | None:
    """The simulator's body, where the world's transitions are the simulator's."""
    dynamics = world.dynamics
    return dynamics.body if isinstance(dynamics, SimulatorWorld) else None
