"""Making envs: a user's own (registered from a module of theirs), missing dependencies, spaces Survive cannot take."""

import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from survive import Survive, SurviveConfig
from survive.cli import main
from survive.envs import make_env
from tests.helpers import TINY, TINY_FLAGS

MODULE = '''
import gymnasium as gym
import numpy as np


class MyEnv(gym.Env):
    """A user's env, written as many are: its constructor takes no render_mode."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self):
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.full(1, 0.1 * self.t, np.float32), 1.0, self.t >= 5 and action == 0, False, {}


gym.register("MyEnv-v0", entry_point=MyEnv, max_episode_steps=20)
'''


@pytest.fixture
def my_module(tmp_path, monkeypatch):
    """``mymodule``, importable, registering ``MyEnv-v0`` when imported (``--env mymodule:MyEnv-v0``)."""
    (tmp_path / "mymodule.py").write_text(textwrap.dedent(MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "mymodule"
    gym.registry.pop("MyEnv-v0", None)
    sys.modules.pop("mymodule", None)  # imported again, and so registered again, by the next test


def test_an_env_whose_constructor_takes_no_render_mode_trains_through_the_library_and_the_cli(my_module, tmp_path):
    agent = Survive(f"{my_module}:MyEnv-v0", config=SurviveConfig(**TINY), seed=0).learn(30)
    assert agent.num_timesteps == 30
    assert agent.episodes > 0
    out = tmp_path / "run"
    assert main(["train", "--env", f"{my_module}:MyEnv-v0", "--steps", "30", "--eval-episodes", "1"] + [
        "--no-progress", "--out", str(out), *TINY_FLAGS,
    ]) == 0  # fmt: skip
    loaded = Survive.load(out / "agent")
    assert loaded.env_id == "mymodule:MyEnv-v0"
    assert loaded.env is not None


def test_asking_such_an_env_for_frames_says_it_cannot_render(my_module):
    with pytest.raises(ValueError, match="its constructor takes no render_mode, so it cannot render frames"):
        make_env(f"{my_module}:MyEnv-v0", render_mode="rgb_array")


def test_an_env_of_a_missing_dependency_names_survives_extra():
    try:
        import Box2D  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("Box2D is installed here")
    with pytest.raises(ValueError, match=r"Box2D is not installed.*pip install 'survive\[box2d\]'"):
        Survive("LunarLander-v3")


@pytest.mark.parametrize("space", [gym.spaces.MultiDiscrete([3, 3]), gym.spaces.MultiBinary(3)])
def test_an_action_space_survive_cannot_take_gets_advice_about_actions_not_observations(space):
    with pytest.raises(ValueError, match="Discrete or a bounded Box action space") as error:
        Survive.from_spaces(gym.spaces.Box(-1, 1, (2,), np.float32), space)
    assert "FlattenObservation" not in str(error.value)
    assert "gymnasium.ActionWrapper" in str(error.value)


def test_env_spec_imports_the_module_an_id_names_and_reads_a_plain_id_as_it_is(my_module):
    from survive.envs import env_spec

    assert env_spec("CartPole-v1").reward_threshold == 475.0
    assert env_spec(f"{my_module}:MyEnv-v0").max_episode_steps == 20  # registered by importing it
    with pytest.raises(gym.error.Error, match="No module named 'no_such_module'"):
        env_spec("no_such_module:X-v0")


def test_an_env_of_other_spaces_is_refused_whether_its_observations_are_larger_or_smaller():
    from survive.envs import check_same_spaces

    env = gym.make("CartPole-v1")
    for shape in ((2,), (6,)):
        observations = gym.spaces.Box(-1.0, 1.0, shape, np.float32)
        with pytest.raises(ValueError, match="do not match the agent's"):
            check_same_spaces(env, observations, env.action_space)
    with pytest.raises(ValueError, match="do not match the agent's"):
        check_same_spaces(env, env.observation_space, gym.spaces.Discrete(3))
    check_same_spaces(env, env.observation_space, env.action_space)  # its own spaces fit


def test_an_id_read_from_a_file_is_made_only_for_survives_own_modules_or_a_registered_id():
    from survive.envs import file_env_id

    assert file_env_id("CartPole-v1") == "CartPole-v1"
    assert file_env_id("survive.suite:LongPole-v0") == "survive.suite:LongPole-v0"
    assert file_env_id("survive:X-v0") == "survive:X-v0"
    # other modules, named before and after "survive" in sorting order, and one that only starts like it
    for module in ("os", "aaa_payload", "zzz_payload", "survivex", "survive_payload"):
        assert file_env_id(f"{module}:NotRegistered-v0") is None, module
    assert file_env_id("os:CartPole-v1") == "CartPole-v1"  # registered already: made without the import


@pytest.mark.parametrize(
    "space",
    [gym.spaces.MultiDiscrete([3, 3]), gym.spaces.Discrete(4), gym.spaces.Box(-1.0, 1.0, (), np.float32)],
)
def test_observations_that_are_not_a_box_with_a_shape_are_refused_with_advice(space):
    with pytest.raises(ValueError, match="needs a Box observation space.*FlattenObservation"):
        Survive.from_spaces(space, gym.spaces.Discrete(2))


@pytest.mark.parametrize(
    ("env_id", "advice"),
    [
        ("FlappyBird-v0", "one of the paper's games: .*make it as 'survive.games:FlappyBird-v0'"),
        ("MinAtar/Breakout-v1", "make it as 'survive.games:MinAtar/Breakout-v1'"),
        ("highway-fast-v0", "make it as 'survive.games:highway-fast-v0'"),
        ("survive/CartPoleLongPole-v1", "made as 'survive.suite:survive/CartPoleLongPole-v1'"),
        ("MyOwnEnv-v0", "a package of your own is made as '<module>:<id>'"),
    ],
)
def test_an_unknown_id_says_how_survive_makes_it(env_id, advice, monkeypatch):
    # unknown to Gymnasium as in a fresh process: a test before may have imported the module that registers it
    monkeypatch.delitem(gym.registry, env_id, raising=False)
    with pytest.raises(ValueError, match=f"cannot make env '{env_id}': .*{advice}"):
        make_env(env_id)


def test_the_cli_and_the_comparison_give_the_same_advice(capsys, monkeypatch):
    monkeypatch.delitem(gym.registry, "FlappyBird-v0", raising=False)
    for command in (["train", "--steps", "10"], ["compare", "--algos", "survive", "--seeds", "1"]):
        assert main([*command, "--env", "FlappyBird-v0"]) != 0
        assert "survive.games:FlappyBird-v0" in capsys.readouterr().err
