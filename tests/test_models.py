import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive
from survive.actions import BoxActions
from survive.models import ConditionedTransitionModel, DangerModel, Normalizer, PerActionTransitionModel, StackedMLP
from survive.models.snapshot import ConditionedSnapshot, PerActionSnapshot, snapshot
from tests.helpers import fit_transitions


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


def torch_rollout(transition, states, actions):
    """The PyTorch model followed step by step: (n, obs_dim), actions (n, horizon[, d]) -> (horizon, n, obs_dim)."""
    visited = []
    for step in range(actions.shape[1]):
        states = transition(states, actions[:, step])
        visited.append(states)
    return torch.stack(visited)


def test_normalizer_fits_data_and_inverts():
    data = torch.randn(500, 3, generator=gen()) * torch.tensor([1.0, 10.0, 0.1]) + 5
    normalizer = Normalizer(3)
    normalizer.fit(data)
    z = normalizer.normalize(data)
    torch.testing.assert_close(z.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(normalizer.denormalize(z), data)
    assert set(normalizer.state_dict()) == {"mean", "std"}  # saved with the weights


def test_normalizer_floors_constant_features():
    normalizer = Normalizer(2, min_std=1e-3)
    normalizer.fit(torch.tensor([[1.0, 2.0], [1.0, 3.0]]))
    assert normalizer.std[0] == pytest.approx(1e-3)


def test_stacked_members_are_independent():
    net = StackedMLP(3, 4, 2, (8,), gen())
    x = torch.randn(3, 5, 4, generator=gen(1))
    out = net(x)
    assert out.shape == (3, 5, 2)
    x2 = x.clone()
    x2[1] += 1.0  # changing member 1's input leaves the others alone
    out2 = net(x2)
    assert torch.equal(out[0], out2[0])
    assert torch.equal(out[2], out2[2])
    assert not torch.equal(out[1], out2[1])


def test_transition_model_learns_per_action_deltas():
    # s' = s + 0.1 for action 0, s - 0.2 for action 1: each action's network must learn its own delta
    model = PerActionTransitionModel(2, 2, (32,), gen())
    states = torch.randn(512, 2, generator=gen(2))
    actions = torch.randint(2, (512,), generator=gen(3))
    next_states = states + torch.where(actions[:, None] == 0, 0.1, -0.2)
    fit_transitions(model, states, actions, next_states)
    predicted = model.predict_all(torch.zeros(1, 2)).detach()
    torch.testing.assert_close(predicted[:, 0], torch.tensor([[0.1, 0.1], [-0.2, -0.2]]), atol=0.02, rtol=0)
    assert model(torch.zeros(2, 2), torch.tensor([1, 0])).shape == (2, 2)


def test_danger_model_starts_at_prior_and_is_in_unit_interval():
    model = DangerModel(4, (16,), prior=0.02, generator=gen())
    values = model(torch.randn(64, 4, generator=gen(1)) * 100)
    torch.testing.assert_close(values, torch.full((64,), 0.02), atol=1e-6, rtol=0)
    labels = torch.rand(64, generator=gen(2))
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    x = torch.randn(64, 4, generator=gen(3))
    for _ in range(50):
        loss = model.loss(x, labels)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    out = model(x * 50)
    assert ((out >= 0) & (out <= 1)).all()


@pytest.mark.parametrize("hidden", [(16,), (16, 8)])
def test_snapshot_matches_torch_models(hidden):
    transition = PerActionTransitionModel(4, 3, hidden, gen())
    danger = DangerModel(4, hidden, 0.1, gen(1))
    with torch.no_grad():
        danger.network.weights[-1].normal_(generator=gen(5))
    states = torch.randn(200, 4, generator=gen(2)) * 3 + 1
    transition.fit_normalizers(states, states * 0.9 + 0.5)
    danger.normalizer.fit(states)
    snapshot = PerActionSnapshot(transition, danger)
    x = torch.randn(20, 4, generator=gen(4))
    with torch.no_grad():
        np.testing.assert_allclose(snapshot.next_states_all(x.numpy()), transition.predict_all(x).numpy(), atol=1e-5)
        np.testing.assert_allclose(snapshot.danger(x.numpy()), danger(x).numpy(), atol=1e-6)
        # a rollout follows each row's own actions, step by step
        actions = torch.randint(3, (20, 5), generator=gen(6))
        np.testing.assert_allclose(
            snapshot.rollout(x.numpy(), actions.numpy()), torch_rollout(transition, x, actions).numpy(), atol=1e-4
        )


def test_rollouts_of_a_diverging_model_stay_finite():
    # a model that doubles the state every step would overflow float32 within ~130 steps of a rollout
    transition = PerActionTransitionModel(2, 2, (8,), torch.Generator().manual_seed(0))
    transition.fit_normalizers(torch.randn(100, 2), torch.randn(100, 2))
    with torch.no_grad():
        for w in transition.networks.weights:
            w.zero_()
        transition.networks.biases[-1].fill_(0.0)
        transition.networks.weights[0][:, :, 0] = 1.0  # hidden unit 0 = x0 + x1 (normalized)
        transition.networks.weights[-1][:, 0, :] = 3.0  # delta grows with the state
    danger = DangerModel(2, (8,), 0.1, torch.Generator().manual_seed(1))
    clipped = PerActionSnapshot(transition, danger).rollout(np.ones((3, 2), np.float32), np.zeros((3, 200), np.int64))
    assert np.isfinite(clipped).all()
    assert np.isfinite(PerActionSnapshot(transition, danger).danger(clipped[-1])).all()
    with np.errstate(over="ignore", invalid="ignore"):
        unclipped = PerActionSnapshot(transition, danger, clip=False).rollout(
            np.ones((3, 2), np.float32), np.zeros((3, 200), np.int64)
        )
    assert not np.isfinite(unclipped).all()  # the case the clipping is for


def _models(actions, hidden=(16,)):
    generator = torch.Generator().manual_seed(0)
    transition = ConditionedTransitionModel(2, actions, hidden, generator)
    transition.fit_normalizers(torch.randn(50, 2) * 3 + 1, torch.randn(50, 2) * 2)
    danger = DangerModel(2, (8,), 0.1, generator)
    danger.normalizer.fit(torch.randn(50, 2))
    torch.nn.init.normal_(danger.network.weights[-1])
    return transition, danger


@pytest.mark.parametrize("hidden", [(), (16,), (16, 8)])
def test_conditioned_snapshot_matches_the_torch_model(hidden):
    actions = BoxActions(gym.spaces.Box(-1, 1, (3,), np.float32))
    transition, danger = _models(actions, hidden)
    frozen = snapshot(transition, danger)
    assert isinstance(frozen, ConditionedSnapshot)
    assert frozen.n_candidates == 27
    x = torch.randn(5, 2)
    with torch.no_grad():
        np.testing.assert_allclose(frozen.next_states_all(x.numpy()), transition.predict_all(x).numpy(), atol=1e-5)
        np.testing.assert_allclose(frozen.danger(x.numpy()), danger(x).numpy(), atol=1e-6)
        sequence = torch.rand(5, 4, 3) * 2 - 1  # float internal actions
        np.testing.assert_allclose(
            frozen.rollout(x.numpy(), sequence.numpy()), torch_rollout(transition, x, sequence).numpy(), atol=1e-4
        )
        # int sequences index the candidate actions
        indices = np.array([[1, 2, 0, 6]] * 5)
        as_floats = frozen.rollout(x.numpy(), actions.candidates[indices])
        np.testing.assert_allclose(frozen.rollout(x.numpy(), indices), as_floats, atol=1e-6)


def test_conditioned_model_learns_how_the_action_moves_the_state():
    actions = BoxActions(gym.spaces.Box(-1, 1, (1,), np.float32))
    model = ConditionedTransitionModel(1, actions, (32,), torch.Generator().manual_seed(0))
    states, pushes = torch.randn(512, 1), torch.rand(512, 1) * 2 - 1
    next_states = states + 0.5 * pushes  # the push, not the state, sets the change
    fit_transitions(model, states, pushes, next_states)
    with torch.no_grad():
        predicted = model(torch.tensor([[0.3], [0.3]]), torch.tensor([[-1.0], [1.0]]))
    np.testing.assert_allclose(predicted.numpy().ravel(), [-0.2, 0.8], atol=0.05)


def test_the_danger_backup_raises_labels_only_when_enabled(tiny_config):
    agent = Survive("CartPole-v1", config=tiny_config, seed=0).learn(200)
    with torch.no_grad():
        agent.models.danger.network.biases[-1].fill_(8.0)  # every predicted next state looks deadly
    states = torch.from_numpy(agent.replay.view("states")[:32])
    labels = torch.zeros(32)
    with_backup = agent.models.danger_loss(states, labels)
    agent.models.config = agent.models.config.replace(danger_bootstrap=False)
    without = agent.models.danger_loss(states, labels)
    assert with_backup < without  # the backup raised the labels towards gamma * D(s') ~ gamma


def test_fit_returns_the_mean_loss_of_its_gradient_steps():
    from survive.models.world import _fit

    weight = torch.nn.Parameter(torch.zeros(()))
    optimizer = torch.optim.SGD([weight], lr=0.0)  # no movement: the losses are the ones given
    losses = iter([1.0, 2.0, 6.0])
    assert _fit(optimizer, 3, lambda: weight * 0 + next(losses)) == pytest.approx(3.0)


def test_the_models_train_at_least_one_step_after_any_episode_and_fit_every_normalizer():
    import gymnasium as gym

    from survive import SurviveConfig
    from survive.actions import action_set
    from survive.buffers import DangerMemory, Memories, ReplayBuffer
    from survive.models.batches import FAILED
    from survive.models.world import SurvivalModels

    config = SurviveConfig(survival_value=True, objective="reward", gradient_steps_per_env_step=0.5)
    models = SurvivalModels(2, action_set(gym.spaces.Discrete(2)), config, torch.Generator().manual_seed(0))
    assert models.gradient_steps(200, 0) == 1
    assert models.gradient_steps(200, 3) == 2
    replay = ReplayBuffer(50, 2, rewards=True, outcomes=True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        replay.add(rng.normal(3.0, 2.0, 2).astype(np.float32), 1, rng.normal(3.0, 2.0, 2).astype(np.float32), 1.0)
    replay.mark_end(FAILED)
    losses = models.update(Memories(replay, DangerMemory(100, 2)), 4)
    assert losses["reward_loss"] is not None
    assert losses["value_loss"] is not None
    mean = torch.from_numpy(replay.view("states")).mean(dim=0)
    for normalizer in (models.danger.normalizer, models.value.normalizer, models.reward.state_normalizer):
        torch.testing.assert_close(normalizer.mean, mean)


def test_the_reward_model_predicts_one_reward_per_transition_and_refuses_ragged_batches():
    import gymnasium as gym

    from survive import SurviveConfig
    from survive.actions import action_set
    from survive.models.world import SurvivalModels

    actions = action_set(gym.spaces.Discrete(2))
    models = SurvivalModels(2, actions, SurviveConfig(objective="reward"), torch.Generator().manual_seed(0))
    states = np.zeros((3, 2), np.float32)
    assert models.rewards(states, np.array([0, 1, 0]), states).shape == (3,)
    with pytest.raises(ValueError, match="one action and next state per state, got 3 states, 2 actions"):
        models.rewards(states, np.array([0, 1]), states)
    plain = SurvivalModels(2, actions, SurviveConfig(), torch.Generator())
    with pytest.raises(ValueError, match="no reward model"):
        plain.rewards(states, np.array([0, 1, 0]), states)
