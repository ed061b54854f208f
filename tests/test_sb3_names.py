"""Stable-Baselines3's names where they mean what SB3 means: tensorboard_log and tb_log_name, log_interval,
EvalCallback's best and last mean reward, set_random_seed, get_parameters."""

import numpy as np
import pytest
import torch

from survive import EvalCallback, Survive, SurviveConfig
from survive.evaluation import make_eval_envs
from tests.helpers import CORRIDOR, TINY, progress_rows


def scalars(folder, tag="charts/episode_length"):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(folder))
    events.Reload()
    return [event.step for event in events.Scalars(tag)] if tag in events.Tags()["scalars"] else []


def test_tensorboard_log_gets_a_run_folder_per_learn_call_as_sb3s_does(tmp_path):
    logs, csv = tmp_path / "tb", tmp_path / "csv"
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=0, log_dir=csv, tensorboard_log=logs)
    agent.learn(60)
    agent.learn(100)
    agent.learn(100, reset_num_timesteps=False)  # continues the last run, in its folder
    agent.learn(60, tb_log_name="cartpole")
    assert sorted(p.name for p in logs.iterdir()) == ["Survive_1", "Survive_2", "cartpole_1"]
    assert scalars(logs / "Survive_1")
    second = scalars(logs / "Survive_2")
    assert second == sorted(second)
    assert second[-1] > 100
    assert not list(csv.glob("events.out.tfevents.*"))
    assert (csv / "progress.csv").is_file()


def test_log_interval_counts_episodes_between_tensorboard_points_and_printed_lines(tmp_path, capsys):
    config = SurviveConfig(**TINY, survival_value=False)  # fails often enough in 400 steps for 6 episodes
    agent = Survive("CartPole-v1", config=config, seed=0, log_dir=tmp_path, verbose=1)
    agent.learn(400, log_interval=3)
    printed = [line for line in capsys.readouterr().out.splitlines() if line.startswith("episode ")]
    assert agent.episodes >= 6
    assert len(progress_rows(tmp_path)) == agent.episodes
    assert [int(line.split()[1].rstrip(":")) for line in printed] == list(range(3, agent.episodes + 1, 3))
    assert len(scalars(tmp_path)) == agent.episodes // 3
    for wrong in (0, 1.5):
        with pytest.raises(ValueError, match="log_interval must be an integer >= 1"):
            agent.learn(10, log_interval=wrong)


def test_eval_callback_keeps_sb3s_best_and_last_mean_reward():
    evaluations = EvalCallback(make_eval_envs(CORRIDOR, 2), eval_freq=10, n_eval_episodes=2, seed=0)
    assert evaluations.best_mean_reward == evaluations.last_mean_reward == -np.inf
    Survive(CORRIDOR, config=SurviveConfig(**TINY), seed=0).learn(40, callback=evaluations)
    means = [mean for _, mean, _ in evaluations.evaluations]
    assert len(means) == 4
    assert evaluations.last_mean_reward == means[-1]
    assert evaluations.best_mean_reward == max(means)
    assert type(evaluations.best_mean_reward) is float


def test_set_random_seed_makes_what_follows_as_the_seed_makes_it_the_models_weights_kept():
    config = SurviveConfig(**TINY)
    weights = Survive("CartPole-v1", config=config, seed=3).get_parameters()["models.danger"]
    first, second, other = (Survive("CartPole-v1", config=config, seed=3) for _ in range(3))
    for agent, seed in ((first, 0), (second, 0), (other, 1)):
        agent.set_random_seed(seed)
        assert agent.seed == seed
    for name, tensor in first.get_parameters()["models.danger"].items():
        assert torch.equal(tensor, weights[name])  # reseeding draws no new weights
    for agent in (first, second, other):
        agent.learn(120)
    assert first.get_parameters()["models.transition"].keys() == second.get_parameters()["models.transition"].keys()
    same = [
        torch.equal(a, b) for a, b in zip(first.models.transition.parameters(), second.models.transition.parameters())
    ]
    apart = [
        torch.equal(a, b) for a, b in zip(first.models.transition.parameters(), other.models.transition.parameters())
    ]
    assert all(same)
    assert not all(apart)
    # the env is reset from the new seed, as an agent made with it would reset it
    fresh = Survive("CartPole-v1", config=config, seed=0).learn(1)
    np.testing.assert_array_equal(first.replay.view("states")[0], fresh.replay.view("states")[0])
    state = first.random.training.bit_generator.state
    first.set_random_seed(None)  # as SB3's: nothing changes
    assert first.random.training.bit_generator.state == state
    assert first.seed == 0


@pytest.mark.parametrize("objective", ["survival", "reward", "value"])
def test_get_parameters_gives_sb3s_shape_a_state_dict_per_network_and_optimizer(objective):
    fields = {"survival_value": True} if objective == "value" else {"objective": objective}
    agent = Survive("CartPole-v1", config=SurviveConfig(**TINY, **fields), seed=0).learn(60)
    parameters = agent.get_parameters()
    names = ["models.transition", "models.danger", "models.transition_optimizer", "models.danger_optimizer"]
    if objective in ("reward", "value"):
        names += [f"models.{objective}", f"models.{objective}_optimizer"]
    assert sorted(parameters) == sorted(names)
    for name, tensor in agent.models.danger.state_dict().items():
        assert torch.equal(parameters["models.danger"][name], tensor)
    assert parameters["models.danger_optimizer"]["state"]  # Adam's moments, after training
    next(iter(parameters["models.danger"].values())).add_(1.0)  # a copy: the agent's weights are untouched
    assert torch.equal(
        next(iter(agent.models.danger.state_dict().values())),
        next(iter(agent.get_parameters()["models.danger"].values())),
    )
