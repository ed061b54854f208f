"""Reward-aware Survive: a reward model beside the danger map, and a planner that maximizes the predicted
return among the plans predicted to stay safe (SurviveConfig(objective="reward"))."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.actions import action_set
from survive.evaluation import evaluate
from survive.models import RewardModel
from survive.models.snapshot import RewardSnapshot
from survive.planning import SafeReturn
from tests.helpers import BALANCE, LEDGE, sequence_scores


class Steps:
    """Fake models on a line: action 1 moves x one step right, 0 stays; danger passes 0.5 past x = 2;
    action 1 pays 1 (model inputs are one-hot)."""

    n_candidates = 2

    def __init__(self):
        self.reward = self

    def rollout(self, states, actions):
        return (states[:, 0][None] + np.cumsum(actions.T, axis=0))[..., None].astype(np.float32)

    def danger_logits(self, states):
        return 4.0 * (states[:, 0] - 2.0)  # the danger passes 0.5 at x = 2 and rises the further right

    def value_logits(self, states):
        return None  # no survival value

    def action_inputs(self, actions):
        return np.eye(2, dtype=np.float32)[actions]

    def rewards(self, states, inputs, next_states):
        return inputs[:, 1]


def test_the_safe_return_objective_takes_the_best_paid_safe_plan_and_else_the_safest():
    sequences = np.array([[[1, 1, 1], [1, 1, 0], [0, 0, 0], [1, 0, 0]]] * 3)  # the same four from three starts
    starts = np.array([[0.0], [1.5], [5.0]], np.float32)
    scores = SafeReturn(threshold=0.5, reward_discount=1.0)(Steps(), starts, sequences)
    # from x = 0: [1, 1, 1] pays 3 but reaches x = 3, ruled out; the safe ones by what they pay, 2, 1, 0
    assert list(np.argsort(scores[0])) == [1, 3, 2, 0]
    assert scores[0, 1] == pytest.approx(-2.0)
    # from x = 1.5 only staying put is safe, whatever it pays; the unsafe ones follow by how far right they
    # go (how dangerous), not by what they pay
    assert list(np.argsort(scores[1])) == [2, 3, 1, 0]
    assert np.all(scores[1, [0, 1, 3]] > scores[1, 2])
    # from x = 5 nothing is safe: the order is the survival objective's
    survival = sequence_scores(Steps(), starts[2:], sequences[2:], "max")[0]
    both = SafeReturn(0.5, 1.0, "max")(Steps(), starts[2:], sequences[2:])[0]
    assert list(np.argsort(both)) == list(np.argsort(survival)) == [2, 3, 1, 0]


def test_the_safe_return_objective_reads_the_survival_value_where_each_plan_ends():
    class Doomed(Steps):
        """x = 2, reached only by the paid plan, is safe itself but doomed beyond it (the value says so)."""

        def danger_logits(self, states):
            return np.full(len(states), -10.0)

        def value_logits(self, states):
            return np.where(states[:, 0] >= 2.0, 10.0, -10.0)

    sequences = np.array([[[1, 1], [1, 0], [0, 0]]])  # ends at x = 2, 1 and 0 from x = 0
    scores = SafeReturn(threshold=0.5, reward_discount=1.0)(Doomed(), np.zeros((1, 1), np.float32), sequences)[0]
    assert list(np.argsort(scores)) == [1, 2, 0]  # the best paid plan whose end the value calls safe
    assert scores[1] == pytest.approx(-1.0)


def test_under_the_survival_score_a_plan_is_safe_when_its_chance_of_failing_is_under_the_threshold():
    # from x = 0.5, one step right (x = 1.5 three times, logits -2) fails with chance 1 - (1 - sigmoid(-2))**3
    # = 0.317, under the threshold 0.35 though its score, -log(1 - 0.317) = 0.381, is over it; two steps
    # right fail with chance 0.99
    sequences = np.array([[[1, 0, 0], [0, 0, 0], [1, 1, 0]]])
    objective = SafeReturn(threshold=0.35, reward_discount=1.0, score="survival")
    scores = objective(Steps(), np.array([[0.5]], np.float32), sequences)[0]
    assert list(np.argsort(scores)) == [0, 1, 2]
    assert scores[0] == pytest.approx(-1.0)


def test_a_plan_whose_return_cannot_be_predicted_is_not_taken_for_it():
    class Unknown(Steps):
        def rewards(self, states, inputs, next_states):
            return np.where(inputs[:, 1] > 0, np.nan, 0.0)  # moving right: the model knows nothing

    sequences = np.array([[[1, 0, 0], [0, 0, 0]]])
    scores = SafeReturn(threshold=0.5, reward_discount=1.0)(Unknown(), np.zeros((1, 1), np.float32), sequences)[0]
    assert np.isfinite(scores).all()
    assert np.argmin(scores) == 1


def test_the_reward_discount_weighs_later_rewards_less():
    sequences = np.array([[[1, 0, 0], [0, 0, 1]]])
    scores = SafeReturn(threshold=1.0, reward_discount=0.5)(Steps(), np.zeros((1, 1), np.float32), sequences)[0]
    assert scores == pytest.approx([-1.0, -0.25])


@pytest.mark.parametrize("space", [gym.spaces.Discrete(3), gym.spaces.Box(-2.0, 2.0, (2,), np.float32)])
def test_the_reward_snapshot_predicts_what_the_reward_model_does(space):
    actions = action_set(space)
    model = RewardModel(3, actions, (8, 8), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    states, next_states = (torch.from_numpy(rng.normal(size=(20, 3)).astype(np.float32)) for _ in range(2))
    model.fit_normalizers(states * 3 + 1, torch.from_numpy(rng.normal(5.0, 2.0, size=200).astype(np.float32)))
    internal = actions.random(rng, 20)
    with torch.no_grad():
        expected = model(states, torch.from_numpy(np.asarray(internal)), next_states).numpy()
    snap = RewardSnapshot(model)
    inputs = snap.action_inputs(np.asarray(internal))
    assert inputs.shape == (20, actions.input_dim)
    got = snap.rewards(states.numpy(), inputs, next_states.numpy())
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)


def test_config_checks_the_objective_and_its_fields():
    with pytest.raises(ValueError, match=r"objective='money' is invalid: expected one of 'survival', 'reward'"):
        SurviveConfig(objective="money")
    with pytest.raises(ValueError, match="planner='greedy' is invalid: expected 'shooting' or 'cem' with objective"):
        SurviveConfig(objective="reward", planner="greedy")
    with pytest.raises(ValueError, match=r"danger_threshold=0.0 is invalid: expected a number in \(0.0, 1.0\]"):
        SurviveConfig(objective="reward", danger_threshold=0.0)
    with pytest.raises(ValueError, match="reward_hidden"):
        SurviveConfig(reward_hidden=(0,))


def test_only_the_reward_objective_keeps_rewards_and_a_reward_model(tiny_config):
    survival = Survive(BALANCE, config=tiny_config, seed=0)
    assert survival.models.reward is None
    assert not survival.replay.has_rewards
    with pytest.raises(ValueError, match="no reward model"):
        survival.predict_rewards(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))
    rewarded = Survive(BALANCE, config=tiny_config, seed=0, objective="reward").learn(60)
    assert rewarded.replay.has_rewards
    assert set(rewarded.replay.view("rewards")) == {1.0}
    assert rewarded.models.losses["reward_loss"] is not None


def test_the_training_log_has_the_reward_models_loss(tmp_path, tiny_config):
    from survive.plots.curves import read_progress

    Survive(BALANCE, config=tiny_config, seed=0, objective="reward", log_dir=tmp_path).learn(60)
    log = read_progress(tmp_path)
    assert np.isfinite(log["reward_loss"]).all()
    assert len(log["reward_loss"]) >= 1
    Survive(BALANCE, config=tiny_config, seed=0, log_dir=tmp_path / "plain").learn(60)
    assert np.isnan(read_progress(tmp_path / "plain")["reward_loss"]).all()


@pytest.mark.learning
def test_the_reward_model_learns_what_the_env_pays():
    agent = Survive(LEDGE, seed=0, objective="reward", plan_horizon=8, plan_sequences=16).learn(600)
    replay = agent.replay
    states, next_states = replay.view("states"), replay.view("next_states")
    actions = replay.view("actions") + 0  # Discrete(3) starts at 0: internal actions are the env's
    predicted = agent.predict_rewards(states, actions, next_states)
    # Ledge pays the next state's x; the x seen span [-1, 1]
    assert np.abs(predicted - next_states[:, 0]).mean() < 0.05
    assert np.abs(replay.view("rewards") - next_states[:, 0]).max() < 1e-6  # what was stored is what was paid
    with pytest.raises(ValueError, match="one action and next state per state, got 2 states, 1 actions"):
        agent.predict_rewards(states[:2], actions[:1], next_states[:2])


@pytest.mark.learning
def test_reward_aware_survive_earns_where_pure_survival_only_stays_alive():
    # Ledge pays x and drops the agent past x = 1: pure survival backs off to the wall (-1 a step);
    # the reward-aware agent stands close to the edge, and does not fall in evaluation
    settings = dict(plan_sequences=16, plan_horizon=8, transition_gradient_steps=20, danger_gradient_steps=20)
    survival = Survive(LEDGE, seed=0, **settings).learn(1500)
    rewarded = Survive(LEDGE, seed=0, objective="reward", **settings).learn(1500)
    survival_return, rewarded_return = evaluate(survival, LEDGE, 2)[0], evaluate(rewarded, LEDGE, 2)[0]
    assert survival_return < 0 < 10 < rewarded_return
    assert rewarded.failures <= 10


def test_a_reward_aware_agent_saves_and_loads_its_reward_model(tmp_path, tiny_config):
    agent = Survive(BALANCE, config=tiny_config, seed=3, objective="reward").learn(80)
    agent.save(tmp_path / "agent")
    loaded = Survive.load(tmp_path / "agent")
    assert loaded.config.objective == "reward"
    for mine, theirs in zip(agent.models.reward.state_dict().values(), loaded.models.reward.state_dict().values()):
        assert torch.equal(mine, theirs)
    np.testing.assert_array_equal(loaded.replay.view("rewards"), agent.replay.view("rewards"))
    obs = np.array([[0.2], [-0.4]], np.float32)
    np.testing.assert_array_equal(agent.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    # learning on after the load: the reward optimizer's moments came back too
    assert loaded.models.reward_optimizer.state_dict()["state"]
    loaded.learn(20, reset_num_timesteps=False)


def test_observe_episode_needs_every_steps_reward_for_the_reward_objective():
    agent = Survive.from_spaces(gym.spaces.Box(-2, 2, (1,)), gym.spaces.Discrete(2), SurviveConfig(objective="reward"))
    observations, actions = np.zeros((3, 1)), np.array([0, 1])
    with pytest.raises(ValueError, match=r"pass rewards=\(T,\)"):
        agent.observe_episode(observations, actions, 1.0, True, False)
    with pytest.raises(ValueError, match="rewards must be 2 finite numbers"):
        agent.observe_episode(observations, actions, 1.0, True, False, rewards=np.array([1.0, np.nan]))
    agent.observe_episode(observations, actions, 1.0, True, False, rewards=np.array([0.5, 1.0]))
    np.testing.assert_array_equal(agent.replay.view("rewards"), [0.5, 1.0])


def test_a_log_written_before_the_reward_column_is_appended_to_in_its_own_columns(tmp_path):
    import csv

    from survive.logger import EPISODE_FIELDS, EpisodeLogger

    old = [name for name in EPISODE_FIELDS if name != "reward_loss"]
    (tmp_path / "progress.csv").write_text(",".join(old) + "\n")
    EpisodeLogger(tmp_path).record(timesteps=5, episode=1, length=5, failures=1, epsilon=0.1, reward_loss=0.3)
    with (tmp_path / "progress.csv").open(newline="") as f:
        header, row = list(csv.reader(f))
    assert header == old
    assert len(row) == len(old)
    assert row[0] == "5"


def test_a_reward_aware_agents_fingerprint_follows_its_reward_model(tiny_config):
    from survive.compare.recorder import policy_fingerprint

    agent = Survive(BALANCE, config=tiny_config, seed=0, objective="reward")
    before = policy_fingerprint(agent)
    with torch.no_grad():
        agent.models.reward.network.biases[-1].add_(1.0)
    assert policy_fingerprint(agent) != before


def test_observe_episode_takes_one_finite_reward_per_step(tiny_config):
    agent = Survive("CartPole-v1", tiny_config.replace(objective="reward"), seed=0)
    states, actions = np.zeros((4, 4), np.float32), np.array([0, 1, 0])
    with pytest.raises(ValueError, match=r"learns from every step's reward; pass rewards=\(T,\)"):
        agent.observe_episode(states, actions, 1.0, True, False)
    for rewards in (np.ones(4), np.ones(2), np.array([1.0, np.nan, 1.0]), np.ones((3, 1))):
        with pytest.raises(ValueError, match="rewards must be 3 finite numbers, one per step"):
            agent.observe_episode(states, actions, 1.0, True, False, rewards=rewards)
    with pytest.raises(ValueError, match="T \\+ 1 observations and T actions, got 3 observations and 3 actions"):
        agent.observe_episode(states[:3], actions, 1.0, True, False, rewards=np.ones(3))
    agent.observe_episode(states, actions, 1.0, True, False, rewards=np.ones(3))
    assert len(agent.replay) == 3
    assert agent.episodes == 1
