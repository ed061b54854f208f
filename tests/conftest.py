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


@pytest.fixture
def trained_agent(tiny_config) -> Survive:
    """An agent that has seen a few failures (enough for every memory and model to be in use)."""
    return Survive("CartPole-v1", config=tiny_config, seed=3).learn(300)


@pytest.fixture
def states() -> np.ndarray:
    return np.random.default_rng(0).normal(scale=0.1, size=(32, 4)).astype(np.float32)
