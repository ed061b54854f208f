"""Survive's learned models and their training: the transition models, the danger map, for the
reward-aware objective the reward model, (``survival_value``) the survival value, and (``amortized``)
the policy network that learns the planner's decisions.

:class:`SurvivalModels` owns the networks and their Adam optimizers. ``update`` trains them on the
agent's memories at an episode's end (the last lines of Algorithm 1), ``snapshot`` hands the planners
a NumPy copy, and ``state_dict`` / ``load_state_dict`` are what a saved agent holds of them.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from survive.actions import Actions
from survive.config import SurviveConfig
from survive.labels import bootstrap_labels
from survive.models import compiled_fit
from survive.models.amortized import AmortizedPolicy
from survive.models.batches import ENDED_SAFELY, FAILED, OutcomeBatch, TrainingData
from survive.models.danger import DangerModel
from survive.models.reward import RewardModel
from survive.models.snapshot import Snapshot, snapshot
from survive.models.stacked import StackedMLP
from survive.models.transition import ConditionedTransitionModel, PerActionTransitionModel, TransitionModel
from survive.state_dicts import load_optimizer, optimizer_steps, optimizer_tensors, prefixed, unprefixed

Losses = dict[str, float | None]
"""Each model's mean loss at its last training (None before it has trained): ``transition_loss``,
``danger_loss`` and, with a reward model, ``reward_loss``."""


class SurvivalModels:
    """The transition, danger and (``objective='reward'``) reward models of one agent, with their optimizers.

    Args:
        obs_dim: state dimension.
        actions: the agent's action set (:mod:`survive.actions`).
        config: sizes, learning rates, batch sizes and gradient steps.
        generator: the source of the initial weights and of every minibatch.
        policy_generator: with ``amortized``, the policy network's own source of initial weights and
            minibatches, so that the other models draw what they would draw without it.
    """

    def __init__(
        self,
        obs_dim: int,
        actions: Actions,
        config: SurviveConfig,
        generator: torch.Generator,
        policy_generator: torch.Generator | None = None,
    ) -> None:
        c = self.config = config
        self.generator = generator
        kind = c.transition_model
        if kind == "auto":
            kind = "conditioned" if actions.continuous else "per_action"
        if kind == "per_action" and actions.continuous:
            raise ValueError(
                f"transition_model='per_action' needs a Discrete action space, got {actions.space}; "
                "use 'conditioned' (or 'auto') for Box actions"
            )
        # built in this order (transition, danger, reward), so the generator's draws are those of every earlier version
        self.transition: TransitionModel = (
            PerActionTransitionModel(
                obs_dim, actions.n_candidates, c.transition_hidden, generator, c.transition_ensemble
            )
            if kind == "per_action"
            else ConditionedTransitionModel(obs_dim, actions, c.transition_hidden, generator, c.transition_ensemble)
        )
        self.danger = DangerModel(obs_dim, c.danger_hidden, c.danger_prior, generator)
        self.transition_optimizer = torch.optim.Adam(self.transition.parameters(), lr=c.transition_lr)
        self.danger_optimizer = torch.optim.Adam(self.danger.parameters(), lr=c.danger_lr)
        # the paper's objective has no reward model: nothing of it is drawn or kept
        self.reward = RewardModel(obs_dim, actions, c.reward_hidden, generator) if c.objective == "reward" else None
        self.reward_optimizer = (
            None if self.reward is None else torch.optim.Adam(self.reward.parameters(), lr=c.reward_lr)
        )
        # the survival value, drawn last: a config without it draws the weights of earlier versions
        self.value = (
            DangerModel(obs_dim, c.value_hidden, c.danger_prior, generator, c.value_ensemble)
            if c.survival_value
            else None
        )
        self.value_optimizer = None if self.value is None else torch.optim.Adam(self.value.parameters(), lr=c.value_lr)
        self.policy, self.policy_optimizer, self.policy_generator = None, None, policy_generator
        if c.amortized:
            if actions.continuous:
                raise ValueError(f"amortized=True needs a Discrete action space, got {actions.space}")
            if policy_generator is None:
                raise ValueError("amortized=True needs a policy_generator of its own")
            self.policy = AmortizedPolicy(obs_dim, actions.n_candidates, c.amortized_hidden, policy_generator)
            self.policy_optimizer = torch.optim.Adam(self.policy.parameters(), lr=c.amortized_lr)
        self.losses: Losses = {"transition_loss": None, "danger_loss": None}
        if self.reward is not None:
            self.losses["reward_loss"] = None
        if self.value is not None:
            self.losses["value_loss"] = None
        if self.policy is not None:
            self.losses["policy_loss"] = None
        self._snapshot: Snapshot | None = None

    def update(self, data: TrainingData, episode_steps: int) -> Losses:
        """Train on the memories after an episode of ``episode_steps`` steps; returns :attr:`losses`.

        The normalizers are refitted to the replay buffer first (``normalize``); the transition models
        learn from its transitions, the danger map from the labelled states once there are both kinds,
        the reward model from the transitions' rewards, the survival value from what followed them, the
        amortized policy (last) from the planner's decisions.
        """
        c = self.config
        self._snapshot = None
        if c.normalize:
            states, next_states = (torch.from_numpy(data.replay_column(k)) for k in ("states", "next_states"))
            self.transition.fit_normalizers(states, next_states)
            for model in (self.danger, self.value):  # both map states alone
                if model is not None:
                    model.normalizer.fit(states)
        if c.transition_gradient_steps:
            steps = self.gradient_steps(c.transition_gradient_steps, episode_steps)
            rows = c.transition_batch_size * c.transition_ensemble  # a minibatch for each member
            if self.compiled(self.transition.mlp, self.transition_optimizer):
                self.losses["transition_loss"] = compiled_fit.fit_transitions(
                    self.transition, self.transition_optimizer, data, steps, rows, self.generator
                )
            else:
                self.losses["transition_loss"] = _fit(
                    self.transition_optimizer,
                    steps,
                    lambda: self.transition.loss(*data.transitions(rows, self.generator)),
                )
        if data.labelled_ready and c.danger_gradient_steps:
            steps = self.gradient_steps(c.danger_gradient_steps, episode_steps)
            if self.compiled(self.danger.network, self.danger_optimizer):
                bootstrap = self.transition if c.danger_bootstrap else None
                self.losses["danger_loss"] = compiled_fit.fit_danger(
                    self.danger,
                    self.danger_optimizer,
                    data,
                    steps,
                    c.danger_batch_size,
                    self.generator,
                    bootstrap,
                    c.gamma,
                )
            else:
                self.losses["danger_loss"] = _fit(
                    self.danger_optimizer,
                    steps,
                    lambda: self.danger_loss(*data.labelled(c.danger_batch_size, self.generator)),
                )
        reward, optimizer = self.reward, self.reward_optimizer
        if reward is not None and optimizer is not None and c.transition_gradient_steps:
            if c.normalize:  # trained beside the transition models, with their sizes
                reward.fit_normalizers(*(torch.from_numpy(data.replay_column(k)) for k in ("states", "rewards")))
            self.losses["reward_loss"] = _fit(
                optimizer,
                self.gradient_steps(c.transition_gradient_steps, episode_steps),
                lambda: reward.loss(*data.rewarded(c.transition_batch_size, self.generator)),
            )
        value, optimizer = self.value, self.value_optimizer
        if value is not None and optimizer is not None and c.value_gradient_steps:
            target = copy.deepcopy(value)  # the bootstrap's copy, fixed while this training runs
            self.losses["value_loss"] = _fit(
                optimizer,
                self.gradient_steps(c.value_gradient_steps, episode_steps),
                lambda: self.value_loss(
                    target, data.outcomes(c.danger_batch_size, c.value_failure_share, self.generator)
                ),
            )
        policy, optimizer = self.policy, self.policy_optimizer
        chosen = data.decision_states() if policy is not None and c.amortized_gradient_steps else None
        if policy is not None and optimizer is not None and chosen is not None and len(chosen):
            if c.normalize:
                policy.normalizer.fit(torch.from_numpy(chosen))
            generator = self.policy_generator
            assert generator is not None  # the constructor refuses amortized without one
            self.losses["policy_loss"] = _fit(
                optimizer,
                self.gradient_steps(c.amortized_gradient_steps, episode_steps),
                lambda: policy.loss(*data.decisions(c.transition_batch_size, generator)),
            )
        return dict(self.losses)

    def value_loss(self, target: DangerModel, batch: OutcomeBatch) -> torch.Tensor:
        """Cross-entropy of V(s) against its TD target (``value_backup``): the discounted probability of
        failing in s's future.

        'taken': gamma * (1 after a failure, 0 after a safe end, else the target copy's V(s')), gamma the
        config's ``value_gamma`` (its ``gamma`` where that is None).
        'candidates': gamma * min over the candidate actions a of D(s'_a) + (1 - D(s'_a)) * V(s'_a), the
        next states s'_a (n_candidates, batch, obs_dim) predicted by the transition models, D the danger
        map and V the target copy: the step's danger taken as its chance of failing, then the future's.
        With a value ensemble each member backs up its own target copy's V.
        """
        assert self.value is not None
        members, rows = self.value.members, len(batch.states)
        with torch.no_grad():
            if self.config.value_backup == "candidates":
                next_states = self.transition.predict_all(batch.states).flatten(0, 1)
                danger = self.danger(next_states)
                ahead_each = danger + (1.0 - danger) * torch.sigmoid(target.member_logits(next_states))
                ahead = ahead_each.reshape(members, -1, rows).amin(dim=1)  # (members, batch)
            else:
                ahead = torch.sigmoid(target.member_logits(batch.next_states))
                ahead = torch.where(
                    batch.outcomes == FAILED, 1.0, torch.where(batch.outcomes == ENDED_SAFELY, 0.0, ahead)
                )
        c = self.config
        return self.value.loss(batch.states, (c.gamma if c.value_gamma is None else c.value_gamma) * ahead)

    def compiled(self, network: StackedMLP, optimizer: torch.optim.Optimizer) -> bool:
        """Whether ``network`` trains in :mod:`survive.models.compiled_fit`'s loops (``compiled_training``)."""
        return self.config.compiled_training and compiled_fit.compilable(network, optimizer)

    def gradient_steps(self, maximum: int, episode_steps: int) -> int:
        """The gradient steps after an episode of ``episode_steps`` steps (``gradient_steps_per_env_step``)."""
        ratio = self.config.gradient_steps_per_env_step
        return maximum if ratio is None else min(maximum, math.ceil(ratio * max(1, episode_steps)))

    def danger_loss(self, states: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the episode labels, raised by the models' one-step backup (``danger_bootstrap``).

        states: (batch, obs_dim); labels: (batch,) in [0, 1].
        """
        if self.config.danger_bootstrap:
            with torch.no_grad():
                next_states = self.transition.predict_all(states)  # (n_candidates, batch, obs_dim)
                next_dangers = self.danger(next_states.flatten(0, 1)).reshape(len(next_states), -1)
            labels = bootstrap_labels(labels, next_dangers, self.config.gamma)
        return self.danger.loss(states, labels)

    def snapshot(self) -> Snapshot:
        """The NumPy copy planners roll out (:mod:`survive.models.snapshot`), made once per training."""
        if self._snapshot is None:
            # predicted states are clipped to the data's range only where it is measured (normalize)
            self._snapshot = snapshot(
                self.transition,
                self.danger,
                clip=self.config.normalize,
                reward=self.reward,
                value=self.value,
                policy=self.policy if self.policy_optimizer and self.policy_optimizer.state else None,  # trained once
                judge=self.config.plan_ensemble,
            )
        return self._snapshot

    def danger_of(self, states: np.ndarray) -> np.ndarray:
        """The danger map: (n, obs_dim) float32 -> (n,) float32 in [0, 1]."""
        with torch.inference_mode():
            return self.danger(torch.from_numpy(states)).numpy()

    def next_states(self, states: np.ndarray) -> np.ndarray:
        """Every candidate action's predicted next state: (n, obs_dim) -> (n_candidates, n, obs_dim)."""
        with torch.inference_mode():
            return self.transition.predict_all(torch.from_numpy(states)).numpy()

    def rewards(self, states: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """The reward model's r(s, a, s'): (n, obs_dim), (n, *action_shape) internal, (n, obs_dim) -> (n,)."""
        if self.reward is None:
            raise ValueError("this agent has no reward model (it needs objective='reward')")
        if not len(states) == len(actions) == len(next_states):
            raise ValueError(
                f"predict_rewards: one action and next state per state, got {len(states)} states, "
                f"{len(actions)} actions and {len(next_states)} next states"
            )
        with torch.inference_mode():
            inputs = torch.from_numpy(np.ascontiguousarray(actions))
            return self.reward(torch.from_numpy(states), inputs, torch.from_numpy(next_states)).numpy()

    def named_state_dicts(self) -> dict[str, dict[str, Any]]:
        """Copies of every network's and optimizer's state dict by name, SB3's ``get_parameters``:
        ``models.transition``, ``models.danger``, their ``*_optimizer``s, and ``models.reward`` and
        ``models.value`` and ``models.policy`` with theirs where the config has them."""
        parts = {
            "transition": self.transition,
            "danger": self.danger,
            "reward": self.reward,
            "value": self.value,
            "policy": self.policy,
            "transition_optimizer": self.transition_optimizer,
            "danger_optimizer": self.danger_optimizer,
            "reward_optimizer": self.reward_optimizer,
            "value_optimizer": self.value_optimizer,
            "policy_optimizer": self.policy_optimizer,
        }
        return {f"models.{name}": copy.deepcopy(part.state_dict()) for name, part in parts.items() if part is not None}

    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor], dict[str, dict[str, float]]]:
        """The weights (normalizer statistics included) by model, the optimizers' moments, and their step counts."""
        weights = {
            **prefixed("transition", self.transition.state_dict()),
            **prefixed("danger", self.danger.state_dict()),
        }
        moments = {
            **prefixed("transition_optimizer", optimizer_tensors(self.transition_optimizer)),
            **prefixed("danger_optimizer", optimizer_tensors(self.danger_optimizer)),
        }
        steps = {
            "transition": optimizer_steps(self.transition_optimizer),
            "danger": optimizer_steps(self.danger_optimizer),
        }
        for name, model, optimizer in (
            ("reward", self.reward, self.reward_optimizer),
            ("value", self.value, self.value_optimizer),
            ("policy", self.policy, self.policy_optimizer),
        ):
            if model is not None and optimizer is not None:
                weights.update(prefixed(name, model.state_dict()))
                moments.update(prefixed(f"{name}_optimizer", optimizer_tensors(optimizer)))
                steps[name] = optimizer_steps(optimizer)
        return weights, moments, steps

    def load_state_dict(
        self, weights: dict[str, torch.Tensor], moments: dict[str, torch.Tensor], steps: dict[str, dict[str, float]]
    ) -> None:
        """Inverse of :meth:`state_dict`, strict: weights that do not fit raise a RuntimeError, a reward
        model without the reward objective a ValueError, a missing step count a KeyError."""
        self.transition.load_state_dict(unprefixed(weights, "transition"), strict=True)
        self.danger.load_state_dict(unprefixed(weights, "danger"), strict=True)
        load_optimizer(self.transition_optimizer, unprefixed(moments, "transition_optimizer"), steps["transition"])
        load_optimizer(self.danger_optimizer, unprefixed(moments, "danger_optimizer"), steps["danger"])
        for name, model, optimizer, needs in (
            ("reward", self.reward, self.reward_optimizer, "objective='reward'"),
            ("value", self.value, self.value_optimizer, "survival_value=True"),
            ("policy", self.policy, self.policy_optimizer, "amortized=True"),
        ):
            if model is not None and optimizer is not None:
                model.load_state_dict(unprefixed(weights, name), strict=True)
                load_optimizer(optimizer, unprefixed(moments, f"{name}_optimizer"), steps.get(name, {}))
            elif unprefixed(weights, name):
                raise ValueError(f"the weights hold a {name} model but the config lacks {needs}")
        self._snapshot = None


def _fit(optimizer: torch.optim.Optimizer, steps: int, loss_fn: Callable[[], torch.Tensor]) -> float:
    """``steps`` gradient steps on fresh minibatches; returns the mean loss."""
    total = 0.0
    for _ in range(steps):
        loss = loss_fn()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.item()
    return total / steps
