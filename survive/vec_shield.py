"""The danger shield for Stable-Baselines3's vectorized envs: one set of models for all the copies.

SB3 trains most algorithms on a ``VecEnv`` of several copies of the env (the zoo's PPO runs 8 on
CartPole-v1). :class:`VecSurviveShield` is SB3's ``VecEnvWrapper`` around it: every copy's actions are
screened by one :class:`survive.shield.DangerShield`, and every copy's episodes teach it, so a failure in
one copy protects them all. Needs ``stable-baselines3`` (``pip install "survive[bench]"``).

SB3's conventions are followed: ``dones`` are terminations or truncations, ``infos[i]["TimeLimit.truncated"]``
tells them apart, and ``infos[i]["terminal_observation"]`` is a finished episode's last observation
(the returned one is already the next episode's first). ``infos[i]["shield"]`` is the shield's report.
For Discrete actions ``env_method("action_masks")`` gives each copy's mask from the shield, which is how
sb3-contrib's MaskablePPO asks a VecEnv for them (``get_action_masks``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from survive.shield import DangerShield, ShieldedEnv


class VecSurviveShield(ShieldedEnv, VecEnvWrapper):
    """A :class:`DangerShield` shared by the ``venv``'s copies; takes DangerShield's keywords, or ``shield``."""

    def __init__(self, venv: VecEnv, shield: DangerShield | None = None, **settings: Any) -> None:
        super().__init__(venv)
        spaces = (venv.observation_space, venv.action_space)
        self.shield = self._adopt(shield, settings, spaces, venv.num_envs, "VecSurviveShield")  # a stream per copy
        self._obs: np.ndarray | None = None
        self._reports: list[dict[str, Any]] = []
        self._sent: list[Any] = []

    def reset(self) -> Any:
        obs = self._observations(self.venv.reset())
        self._obs = obs
        for i in range(self.num_envs):
            self.shield.begin(i, obs[i])
        return obs

    @staticmethod
    def _observations(obs: Any) -> np.ndarray:
        if not isinstance(obs, np.ndarray):  # Dict or Tuple observations: Survive needs one Box
            raise TypeError(f"VecSurviveShield needs array observations (a Box space), got {type(obs).__name__}")
        return obs

    def action_masks(self) -> np.ndarray:
        """Each copy's discrete actions the shield lets through now: (num_envs, n) bool
        (:meth:`DangerShield.action_masks`, all copies in one pass through the models)."""
        if self._obs is None:
            raise RuntimeError("VecSurviveShield.action_masks: reset the env first")
        # copies with masks of their own (illegal moves, sb3-contrib's ActionMasker): both must allow
        legal = np.stack(self.venv.env_method("action_masks")) if self.venv.has_attr("action_masks") else None
        return self.shield.action_masks(self._obs, legal)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        """SB3's call on the copies, but ``action_masks`` is answered by the shield (the copies know nothing
        of it): one mask per copy in ``indices``, as MaskablePPO's ``get_action_masks`` reads them."""
        if method_name != "action_masks":
            return self.venv.env_method(method_name, *args, indices=indices, **kwargs)
        masks = self.action_masks()
        return [masks[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """SB3's attribute read on the copies; ``action_masks`` is the shield's, one callable per copy."""
        if attr_name != "action_masks" or self.shield.survive.actions.continuous:
            return self.venv.get_attr(attr_name, indices)
        return [lambda i=i: self.action_masks()[i] for i in self._get_indices(indices)]

    def has_attr(self, attr_name: str) -> bool:
        """Whether the copies have ``attr_name``; ``action_masks`` for Discrete actions, which the shield gives."""
        if attr_name == "action_masks" and not self.shield.survive.actions.continuous:
            return True
        return self.venv.has_attr(attr_name)

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("VecSurviveShield.step: reset the env first")
        screened = [self.shield.intervene(self._obs[i], actions[i]) for i in range(self.num_envs)]
        self._sent = [sent for sent, _ in screened]
        self._reports = [report for _, report in screened]
        sent = [np.asarray(action, dtype=actions.dtype).reshape(actions.shape[1:]) for action in self._sent]
        self.venv.step_async(np.stack(sent))

    def step_wait(self) -> Any:
        returned, rewards, dones, infos = self.venv.step_wait()
        obs = self._observations(returned)
        for i in range(self.num_envs):
            infos[i]["shield"] = {**self._reports[i], "reward": float(rewards[i])}
            if dones[i]:
                truncated = bool(infos[i].get("TimeLimit.truncated", False))
                last = infos[i].get("terminal_observation", obs[i])
                self.shield.record(i, self._sent[i], last, float(rewards[i]), not truncated, truncated, infos[i])
                self.shield.begin(i, obs[i])
            else:
                self.shield.record(i, self._sent[i], obs[i], float(rewards[i]), False, False, infos[i])
        self._obs = obs
        replaced = np.array([report["replaced"] for report in self._reports])
        return obs, (rewards - self.shield.penalty * replaced).astype(rewards.dtype), dones, infos
