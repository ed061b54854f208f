"""A survival value fitted on the simulator itself: the score of a state a plan ends in, with nothing
learned from the agent's own experience, to tell what such a value can do for the planner.

V(s) is the discounted probability of failing in s's future under the best of the candidate actions:

    V(s) = 1 where the env's rule fires, else  D(s) + (1 - D(s)) * discount * min over a of V(f(s, a)),

with f the simulator and D the graded rule's danger (:class:`~survive.diagnostics.worlds.RuleDanger`,
a soft chance of failing in each state). It is fitted by value iteration: each round plays a few
episodes with the one-step search over V itself (a random candidate with probability ``epsilon``),
keeps the states visited, and regresses the network's logits on the targets' logits for a sample of
them (log-odds keep small values apart: a state 40 steps from its failure from one 60 steps from it).
Each round's targets look one step further ahead, so rounds set how far V sees (as a TD target
does); the agent's own ``survival_value`` is the on-policy form of the same quantity, learned from its
transitions.

A fit given a ``checkpoint`` file saves V, the states kept and its record there every ``checkpoint_every``
rounds, and a fit started again with the same file and settings goes on from the last one (with a fresh
optimizer and a generator seeded by the round: a resumed fit is a valid continuation, not bit for bit the
unbroken one).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from survive.actions import Actions
from survive.diagnostics.bodies import Body
from survive.diagnostics.worlds import RuleDanger, SimulatorWorld
from survive.files import write_whole
from survive.models.logits import sigmoid

LOGIT_CLIP = 15.0
"""Targets are regressed as logits within +/- this (a probability of 3e-7 to 1 - 3e-7)."""


@dataclass(frozen=True)
class FitSettings:
    """How :func:`fit_survival_value` fits: rounds of value iteration, V's discount per env step, episodes
    played per round (each at most ``episode_steps``), the chance of a random candidate while playing,
    targets computed per round, Adam steps per round (minibatches of 256, learning rate ``lr``), the most
    recent states kept, the network's hidden widths and the seed of everything random."""

    rounds: int = 200
    discount: float = 0.97
    episodes: int = 3
    episode_steps: int = 300
    epsilon: float = 0.1
    targets: int = 1000
    fit_steps: int = 200
    lr: float = 1e-3
    states_kept: int = 30_000
    hidden: tuple[int, ...] = (128, 128)
    seed: int = 0
    keep: str = "last"
    """Which round's value the fit returns: "last", or "best": the one whose episodes stood longest (mean
    steps of the round it played, the latest of ties). Value iteration on the states the search itself
    visits is not monotone: Hopper's fit stood 1,000 steps for dozens of rounds, then fell back."""


class FittedValue:
    """V(s) as a tanh network of the normalized observation: ``value_logits`` (n, obs_dim) -> (n,) float32."""

    def __init__(self, obs_dim: int, hidden: Sequence[int] = (128, 128), seed: int = 0) -> None:
        widths = [obs_dim, *hidden]
        layers: list[torch.nn.Module] = []
        with torch.random.fork_rng():  # seeded weights, the caller's own random state left as it was
            torch.manual_seed(seed)
            for a, b in zip(widths[:-1], widths[1:]):
                layers += [torch.nn.Linear(a, b), torch.nn.Tanh()]
            self.net = torch.nn.Sequential(*layers, torch.nn.Linear(widths[-1], 1))
        self.hidden, self.obs_dim = tuple(hidden), obs_dim
        self.mean, self.std = np.zeros(obs_dim), np.ones(obs_dim)

    def inputs(self, states: np.ndarray) -> torch.Tensor:
        return torch.as_tensor((np.asarray(states, np.float64) - self.mean) / self.std, dtype=torch.float32)

    def value_logits(self, states: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.net(self.inputs(states)).squeeze(-1).numpy()

    def save(self, path: str | Path, extra: dict[str, torch.Tensor] | None = None, note: str = "") -> None:
        """One safetensors file, written whole (a temporary file moved into place): the network's weights,
        the normalizer and ``extra`` tensors; the widths and ``note`` in its metadata."""
        from safetensors.torch import save

        tensors = {f"net.{k}": v.contiguous() for k, v in self.net.state_dict().items()}
        tensors.update(mean=torch.as_tensor(self.mean), std=torch.as_tensor(self.std), **(extra or {}))
        write_whole(path, save(tensors, metadata={"hidden": json.dumps(list(self.hidden)), "note": note}))

    def tensors(self) -> dict[str, torch.Tensor]:
        """A copy of what the value is: the network's weights (``net.*``) and the normalizer (``mean``, ``std``)."""
        tensors = {f"net.{k}": v.detach().clone() for k, v in self.net.state_dict().items()}
        return {**tensors, "mean": torch.as_tensor(self.mean).clone(), "std": torch.as_tensor(self.std).clone()}

    def load_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Become the value of :meth:`tensors`' copy."""
        self.net.load_state_dict({k[len("net.") :]: v for k, v in tensors.items() if k.startswith("net.")})
        self.mean, self.std = tensors["mean"].numpy(), tensors["std"].numpy()

    @classmethod
    def load(cls, path: str | Path) -> FittedValue:
        return cls._read(path)[0]

    @classmethod
    def _read(cls, path: str | Path) -> tuple[FittedValue, dict[str, torch.Tensor], str]:
        """The value in ``path``, the other tensors there and its note."""
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as file:
            metadata = file.metadata() or {}
            tensors = {key: file.get_tensor(key) for key in file.keys()}  # noqa: SIM118 (safe_open is no dict)
        hidden = json.loads(metadata["hidden"])
        value = cls(len(tensors["mean"]), hidden)
        value.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        value.mean, value.std = tensors["mean"].numpy(), tensors["std"].numpy()
        extra = {k: v for k, v in tensors.items() if not k.startswith("net.") and k not in ("mean", "std")}
        return value, extra, metadata.get("note", "")


def fit_survival_value(
    env_id: str,
    body: Body,
    actions: Actions,
    settings: FitSettings | None = None,
    progress: bool = False,
    checkpoint: str | Path | None = None,
    checkpoint_every: int = 10,
) -> tuple[FittedValue, dict[str, Any]]:
    """Fit V on ``body``'s simulator over ``actions``' candidates (module docstring); returns it and a
    record of the fit (its settings, each round's episode lengths and loss, the seconds). ``checkpoint``:
    a file to save the fit in as it goes and to resume it from (module docstring)."""
    from tqdm.auto import tqdm

    s = settings or FitSettings()
    rng, generator = np.random.default_rng(s.seed), torch.Generator().manual_seed(s.seed)
    world = SimulatorWorld(body, actions, RuleDanger(body, graded=True))
    value = FittedValue(body.obs_dim, s.hidden, s.seed)
    if s.keep not in ("last", "best"):
        raise ValueError(f"FitSettings.keep must be 'last' or 'best', got {s.keep!r}")
    kept, rounds, seconds = np.empty((0, body.obs_dim)), [], 0.0
    best: dict[str, Any] = {"steps": -1.0, "round": None, "tensors": None}
    record = {"env": env_id, "settings": asdict(s), "candidates": actions.n_candidates}
    if checkpoint is not None and Path(checkpoint).exists():
        value, extra, note = FittedValue._read(checkpoint)
        saved = json.loads(note)

        def fit_of(r: dict[str, Any]) -> Any:  # what must agree to go on: all but how many rounds in all
            return json.loads(json.dumps({**r, "settings": {**(r.get("settings") or {}), "rounds": None}}))

        if fit_of({k: saved.get(k) for k in record}) != fit_of(record):
            raise ValueError(
                f"{checkpoint} holds a fit with other settings ({saved['settings']}); remove it to start again"
            )
        kept, rounds, seconds = extra["kept"].numpy(), saved["rounds"], saved["seconds"]
        if saved.get("best_round") is not None:
            best = {
                "steps": saved["best_steps"],
                "round": saved["best_round"],
                "tensors": {k[len("best.") :]: v for k, v in extra.items() if k.startswith("best.")},
            }
        rng, generator = (
            np.random.default_rng([s.seed, len(rounds)]),
            torch.Generator().manual_seed(s.seed + len(rounds)),
        )
    optimizer = torch.optim.Adam(value.net.parameters(), lr=s.lr)
    env, began = gym.make(env_id), time.perf_counter()
    bar = tqdm(
        range(len(rounds), s.rounds),
        desc="Fitting V",
        unit="round",
        disable=not progress,
        initial=len(rounds),
        total=s.rounds,
    )
    for index in bar:
        lengths: list[int] = []
        for _ in range(s.episodes):  # the first round plays at random: V knows nothing yet
            visited = _episode(env, world, value, actions, rng, 1.0 if index == 0 else s.epsilon, s.episode_steps)
            kept, lengths = np.concatenate([kept, visited])[-s.states_kept :], [*lengths, len(visited)]
        if s.keep == "best" and index > 0 and np.mean(lengths) >= best["steps"]:  # the value that played them
            best = {"steps": float(np.mean(lengths)), "round": index - 1, "tensors": value.tensors()}
        value.mean, value.std = kept.mean(0), kept.std(0) + 1e-3
        sample = kept[rng.choice(len(kept), min(s.targets, len(kept)), replace=False)]
        x, y = value.inputs(sample), torch.as_tensor(_target_logits(world, value, sample, s.discount))
        for _ in range(s.fit_steps):
            rows = torch.randint(len(x), (256,), generator=generator)
            loss = ((value.net(x[rows]).squeeze(-1) - y[rows]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        rounds.append({"episode_steps": lengths, "loss": round(loss.item(), 5)})
        bar.set_postfix(steps=int(np.mean(lengths)), loss=f"{loss.item():.4f}", refresh=False)
        if checkpoint is not None and (len(rounds) % checkpoint_every == 0 or len(rounds) == s.rounds):
            so_far = {**record, "rounds": rounds, "seconds": round(seconds + time.perf_counter() - began, 1)}
            so_far.update(best_steps=best["steps"], best_round=best["round"])
            extra = {"kept": torch.as_tensor(kept), **{f"best.{k}": v for k, v in (best["tensors"] or {}).items()}}
            value.save(checkpoint, extra, json.dumps(so_far))
    env.close()
    done = {**record, "rounds": rounds, "seconds": round(seconds + time.perf_counter() - began, 1)}
    if s.keep == "best" and best["tensors"] is not None:
        value.load_tensors(best["tensors"])
        done.update(kept_round=best["round"], kept_round_steps=best["steps"])
    return value, done


def _target_logits(world: SimulatorWorld, value: FittedValue, states: np.ndarray, discount: float) -> np.ndarray:
    """The value-iteration targets of ``states`` (n, obs_dim) as logits (n,) float32."""
    body = world.body
    after = world.next_states_all(states)  # (n_candidates, n, obs_dim)
    flat = after.reshape(-1, after.shape[-1])
    ahead = np.where(body.terminated(flat), 1.0, sigmoid(value.value_logits(flat).astype(np.float64)))
    best = ahead.reshape(after.shape[:2]).min(axis=0)
    danger = sigmoid(world.danger.danger_logits(states).astype(np.float64))
    target = np.where(body.terminated(states), 1.0, danger + (1.0 - danger) * discount * best)
    edge = 1.0 / (1.0 + np.exp(LOGIT_CLIP))  # sigmoid(-LOGIT_CLIP)
    target = np.clip(target, edge, 1.0 - edge)
    return np.log(target / (1.0 - target)).astype(np.float32)


def _episode(
    env: gym.Env,
    world: SimulatorWorld,
    value: FittedValue,
    actions: Actions,
    rng: np.random.Generator,
    epsilon: float,
    steps: int,
) -> np.ndarray:
    """One episode from a random start, each action the candidate whose next state V scores lowest (a random
    one with probability ``epsilon``): -> the observations it visited, (length, obs_dim)."""
    observation, _ = env.reset(seed=int(rng.integers(2**31)))
    visited = []
    for _ in range(steps):
        visited.append(np.asarray(observation, np.float64))
        if rng.random() < epsilon:
            pick = int(rng.integers(actions.n_candidates))
        else:
            after = world.next_states_all(visited[-1][None])[:, 0]
            scores = np.where(world.body.terminated(after), np.inf, value.value_logits(after))
            pick = int(np.argmin(scores))
        move = actions.candidates[pick]  # an index of a discrete space, a push of a box
        observation, _, terminated, truncated, _ = env.step(actions.to_env(np.asarray(move)[None])[0])
        if terminated or truncated:
            break
    return np.array(visited)
