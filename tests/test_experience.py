"""Algorithm 1's second half (survive.experience): what each step stores and what an ended episode teaches,
whether the agent played it (learn) or another controller did (observe_episode)."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.failure import EpisodeEnd
from tests.helpers import TINY


class Recorder(gym.Wrapper):
    """Everything an env gave and took: ("reset", obs) and ("step", action, obs, reward, terminated, truncated)."""

    def __init__(self, env):
        super().__init__(env)
        self.log = []

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.log.append(("reset", obs))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.log.append(("step", action, obs, reward, terminated, truncated))
        return obs, reward, terminated, truncated, info


def test_observing_an_agents_own_episodes_trains_the_same_models_as_learning_them():
    config = SurviveConfig(**TINY)
    env = Recorder(gym.make("CartPole-v1"))
    learner = Survive(env, config=config, seed=5).learn(200)
    watcher = Survive.from_spaces(env.observation_space, env.action_space, config, seed=5)
    episode = []
    for entry in env.log:
        episode.append(entry)
        if entry[0] == "step" and (entry[4] or entry[5]):  # terminated or truncated: hand over the episode
            observations = [episode[0][1], *(e[2] for e in episode[1:])]
            actions = [e[1] for e in episode[1:]]
            watcher.observe_episode(np.stack(observations), np.array(actions), *episode[-1][3:], {})
            episode = []
    assert watcher.failures == learner.failures > 1
    assert watcher.episodes == learner.episodes
    for mine, theirs in zip(watcher.models.danger.state_dict().values(), learner.models.danger.state_dict().values()):
        assert torch.equal(mine, theirs)
    for mine, theirs in zip(watcher.models.transition.parameters(), learner.models.transition.parameters()):
        assert torch.equal(mine, theirs)


@pytest.mark.parametrize("share, dangerous", [(None, 4), (0.5, 3), (1.0, 4)])
def test_reverse_horizon_share_shortens_the_head_of_short_episodes(share, dangerous):
    # with H_r = 10 every state of a short failed episode is in the head, unless a share limits it
    from tests.helpers import GridWorld

    config = SurviveConfig(
        reverse_horizon=10, reverse_horizon_share=share, transition_gradient_steps=0, danger_gradient_steps=0,
        survival_value=False,  # the episode below skips the replay buffer, which the value learns from
    )  # fmt: skip
    agent = Survive(GridWorld(), config=config, seed=0)
    start = np.zeros(agent.obs_dim, np.float32)
    experience = agent.experience
    experience.remember(experience.stretch([start] * 4, EpisodeEnd(start, -1.0, True, False, {})))  # 3 steps
    # the head is min(H_r, ceil(share * 3)) + 1 states; the rest of the episode is safe
    assert len(agent.danger_memory.dangerous) == dangerous
    assert len(agent.danger_memory.dangerous) + len(agent.danger_memory.safe) == 4
