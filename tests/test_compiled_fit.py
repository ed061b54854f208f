"""The compiled gradient steps (survive.models.compiled_fit) against PyTorch's loop they replace: the same
minibatches, the same Adam steps to float32 rounding, Adam's state kept where PyTorch keeps it, and the
PyTorch path wherever the loops do not apply."""

import copy
import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive.actions import BoxActions, action_set
from survive.buffers import DangerMemory, Memories, ReplayBuffer
from survive.config import SurviveConfig
from survive.models import compiled_fit
from survive.models.world import SurvivalModels, _fit

OBS_DIM = 3


def _models(conditioned=False, **config):
    space = gym.spaces.Box(-1, 1, (2,), np.float32) if conditioned else gym.spaces.Discrete(3)
    actions = BoxActions(space, levels=3) if conditioned else action_set(space)
    sizes = {"transition_hidden": (16,), "danger_hidden": (16,), "transition_lr": 1e-2, "danger_lr": 1e-2}
    config = SurviveConfig(**{**sizes, **config})
    return SurvivalModels(OBS_DIM, actions, config, torch.Generator().manual_seed(0))


def _memories(conditioned=False):
    """A replay buffer of 60 transitions whose next state depends on the action, and labelled states."""
    rng = np.random.default_rng(0)
    shape, dtype = ((2,), np.float32) if conditioned else ((), np.int64)
    replay = ReplayBuffer(100, OBS_DIM, action_shape=shape, action_dtype=dtype)
    for _ in range(60):
        state = rng.normal(0, 1, OBS_DIM).astype(np.float32)
        action = rng.uniform(-1, 1, 2).astype(np.float32) if conditioned else int(rng.integers(3))
        push = np.sum(action) if conditioned else action - 1.0
        replay.add(state, action, (state * 0.9 + 0.3 * push).astype(np.float32))
    danger = DangerMemory(100, OBS_DIM)
    states = rng.normal(0, 1, (40, OBS_DIM)).astype(np.float32)
    labels = np.where(states[:, 0] > 0.5, 0.9 ** np.arange(40) % 1.0 + 0.05, 0.0).astype(np.float32)
    danger.add(states, labels, np.ones(40, bool))
    return Memories(replay, danger)


def _fitted_transitions(models, compiled, data, steps, seed=5):
    c, generator = models.config, torch.Generator().manual_seed(seed)
    rows = c.transition_batch_size * c.transition_ensemble  # as SurvivalModels.update draws them
    if compiled:
        return compiled_fit.fit_transitions(
            models.transition, models.transition_optimizer, data, steps, rows, generator
        )
    return _fit(models.transition_optimizer, steps, lambda: models.transition.loss(*data.transitions(rows, generator)))


def _fitted_danger(models, compiled, data, steps, seed=5):
    c, generator = models.config, torch.Generator().manual_seed(seed)
    if compiled:
        bootstrap = models.transition if c.danger_bootstrap else None
        return compiled_fit.fit_danger(
            models.danger, models.danger_optimizer, data, steps, c.danger_batch_size, generator, bootstrap, c.gamma
        )
    return _fit(
        models.danger_optimizer, steps, lambda: models.danger_loss(*data.labelled(c.danger_batch_size, generator))
    )


def _assert_same_training(a, b, module, optimizers, atol):
    for (name, p), q in zip(getattr(a, module).named_parameters(), getattr(b, module).parameters()):
        np.testing.assert_allclose(p.detach().numpy(), q.detach().numpy(), atol=atol, rtol=1e-4, err_msg=name)
    for optimizer in optimizers:
        sa, sb = getattr(a, optimizer).state_dict()["state"], getattr(b, optimizer).state_dict()["state"]
        assert sa.keys() == sb.keys()
        for key in sa:
            assert float(sa[key]["step"]) == float(sb[key]["step"])
            for moment in ("exp_avg", "exp_avg_sq"):
                np.testing.assert_allclose(sa[key][moment].numpy(), sb[key][moment].numpy(), atol=atol, rtol=1e-3)


def _normalized(models, data):
    replay = data.replay
    states, next_states = (torch.from_numpy(replay.view(k)) for k in ("states", "next_states"))
    models.transition.fit_normalizers(states, next_states)
    models.danger.normalizer.fit(states)


@pytest.mark.parametrize("conditioned", [False, True])
@pytest.mark.parametrize("steps", [1, 40])
@pytest.mark.parametrize("ensemble", [1, 3])
def test_transition_steps_match_pytorchs(conditioned, steps, ensemble):
    torch.set_num_threads(1)
    data = _memories(conditioned)
    models = _models(conditioned, transition_ensemble=ensemble)
    _normalized(models, data)
    plain, compiled = models, copy.deepcopy(models)
    loss = _fitted_transitions(plain, False, data, steps)
    assert _fitted_transitions(compiled, True, data, steps) == pytest.approx(loss, rel=1e-4)
    _assert_same_training(plain, compiled, "transition", ["transition_optimizer"], atol=1e-5)
    # and a second call goes on from the moments and step counts the first left
    loss = _fitted_transitions(plain, False, data, 3, seed=6)
    assert _fitted_transitions(compiled, True, data, 3, seed=6) == pytest.approx(loss, rel=1e-4)
    _assert_same_training(plain, compiled, "transition", ["transition_optimizer"], atol=1e-5)


@pytest.mark.parametrize("conditioned", [False, True])
@pytest.mark.parametrize("bootstrap", [True, False])
def test_danger_steps_match_pytorchs(conditioned, bootstrap):
    torch.set_num_threads(1)
    data = _memories(conditioned)
    models = _models(conditioned, danger_bootstrap=bootstrap)
    _normalized(models, data)
    _fitted_transitions(models, False, data, 30)  # next states that differ by action, for the backup
    plain, compiled = models, copy.deepcopy(models)
    loss = _fitted_danger(plain, False, data, 40)
    assert _fitted_danger(compiled, True, data, 40) == pytest.approx(loss, rel=1e-4)
    _assert_same_training(plain, compiled, "danger", ["danger_optimizer"], atol=1e-5)


def test_the_backup_raises_the_labels():
    """Without the backup the compiled steps learn other weights than with it: it is not ignored."""
    torch.set_num_threads(1)
    data = _memories()
    models = _models()
    _normalized(models, data)
    _fitted_transitions(models, False, data, 30)
    with torch.no_grad():  # a danger map that sees the next states as dangerous
        models.danger.network.biases[-1].fill_(2.0)
    with_backup, without, pytorchs = models, copy.deepcopy(models), copy.deepcopy(models)
    without.config = dataclasses.replace(models.config, danger_bootstrap=False)
    raised, plain = _fitted_danger(with_backup, True, data, 10), _fitted_danger(without, True, data, 10)
    assert raised < plain - 0.5  # targets near the map's own 0.88 against labels mostly 0
    assert raised == pytest.approx(_fitted_danger(pytorchs, False, data, 10), rel=1e-4)


def test_chunks_take_the_same_steps(monkeypatch):
    torch.set_num_threads(1)
    data = _memories()
    models = _models()
    _normalized(models, data)
    whole, chunked = models, copy.deepcopy(models)
    loss = _fitted_transitions(whole, True, data, 25)
    monkeypatch.setattr(compiled_fit, "CHUNK_FLOATS", 1000)  # 1000 // (128 * 7 floats): one step a chunk
    assert _fitted_transitions(chunked, True, data, 25) == pytest.approx(loss, rel=1e-12)
    for p, q in zip(whole.transition.parameters(), chunked.transition.parameters()):
        assert torch.equal(p, q)
    assert float(chunked.transition_optimizer.state_dict()["state"][0]["step"]) == 25


def test_update_trains_in_the_loops_only_where_they_apply(monkeypatch):
    calls = []
    monkeypatch.setattr(compiled_fit, "fit_squared_error", lambda *a: calls.append("transition") or np.zeros(len(a[0])))
    monkeypatch.setattr(compiled_fit, "fit_cross_entropy", lambda *a: calls.append("danger") or np.zeros(len(a[0])))
    data = _memories()
    _models().update(data, 4)  # on by default
    assert calls == ["transition", "danger"]
    calls.clear()
    _models(compiled_training=False).update(data, 4)
    _models(transition_hidden=(8, 8), danger_hidden=(8, 8), planner="greedy").update(data, 4)  # two hidden layers
    assert calls == []


def test_compilable_takes_only_a_plain_adam_over_one_hidden_layer():
    models = _models()
    network = models.danger.network
    assert compiled_fit.compilable(network, models.danger_optimizer)
    assert not compiled_fit.compilable(network, torch.optim.Adam(network.parameters(), weight_decay=1e-4))
    assert not compiled_fit.compilable(network, torch.optim.Adam(network.parameters(), amsgrad=True))
    assert not compiled_fit.compilable(network, torch.optim.SGD(network.parameters(), lr=0.1))
    assert not compiled_fit.compilable(network, models.transition_optimizer)  # another network's parameters
    deep = _models(transition_hidden=(8, 8), danger_hidden=(8, 8), planner="greedy")
    assert not compiled_fit.compilable(deep.danger.network, deep.danger_optimizer)


@pytest.mark.parametrize("conditioned", [False, True])
def test_a_thousand_steps_on_the_same_memories_end_at_pytorchs_losses(conditioned):
    """Five trainings of 200 + 200 steps: rounding drifts the weights apart, but the losses on the whole
    memories stay PyTorch's (a bias, a side that learns worse, would open a gap; drift stays ~1e-6)."""
    torch.set_num_threads(1)
    data = _memories(conditioned)
    models = _models(conditioned)
    _normalized(models, data)
    ends = []
    for compiled in (False, True):
        trained = copy.deepcopy(models)
        for episode in range(5):
            _fitted_transitions(trained, compiled, data, 200, seed=episode)
            _fitted_danger(trained, compiled, data, 200, seed=100 + episode)
        replay, (states, labels) = data.replay, data.danger_memory.labelled()
        with torch.no_grad():
            transitions = (torch.from_numpy(replay.view(k)) for k in ("states", "actions", "next_states"))
            ends.append(
                (
                    float(trained.transition.loss(*transitions)),
                    float(trained.danger_loss(*map(torch.from_numpy, (states, labels)))),
                )
            )
    assert ends[1] == pytest.approx(ends[0], rel=1e-3)
