import copy

import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from tests.helpers import TINY


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture
def tiny_config() -> SurviveConfig:
    return SurviveConfig(**TINY)


@pytest.fixture(scope="module")
def _trained_once() -> Survive:
    """An agent that has seen a few failures (enough for every memory and model to be in use), trained once
    per test module."""
    torch.set_num_threads(1)
    return Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=3).learn(300)


@pytest.fixture
def trained_agent(_trained_once) -> Survive:
    """A copy of the module's trained agent, so that a test may change it (learn, set_planning, reseed)
    and the next test still gets the agent as it was trained."""
    return copy.deepcopy(_trained_once)


@pytest.fixture
def states() -> np.ndarray:
    return np.random.default_rng(0).normal(scale=0.1, size=(32, 4)).astype(np.float32)
