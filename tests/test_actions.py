"""Action sets: a Discrete space's numbers, and a Box space's internal form in [-1, 1]^d, its candidate
pushes and its random draws (what exploration takes)."""

import gymnasium as gym
import numpy as np
import torch

from survive.actions import BoxActions, DiscreteActions, action_set


def test_box_actions_scale_to_the_bounds_and_offer_grid_or_axis_candidates():
    actions = BoxActions(gym.spaces.Box(np.array([0, -4], np.float32), np.array([2, 4], np.float32)))
    np.testing.assert_allclose(
        actions.to_env(np.array([[-1.0, -1.0], [0.0, 0.5], [1.0, 3.0]])), [[0, -4], [1, 2], [2, 4]]
    )
    assert actions.to_env(np.array([[1.0, 0.0]])).dtype == np.float32
    # up to 3 dimensions the candidates are the grid {-1, 0, 1}^d, no push first
    assert actions.n_candidates == 9
    assert (actions.candidates[0] == 0).all()
    assert {tuple(c) for c in actions.candidates.tolist()} == {(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)}
    wide = BoxActions(gym.spaces.Box(-1, 1, (6,), np.float32))  # past that: no push, then each axis both ways
    np.testing.assert_array_equal(wide.candidates, np.concatenate([np.zeros((1, 6)), np.eye(6), -np.eye(6)]))
    assert wide.candidate_labels()[:3] == ["0", "+a0", "+a1"]
    draws = actions.random(np.random.default_rng(0), 1000)
    assert draws.shape == (1000, 2)
    assert draws.min() >= -1
    assert draws.max() <= 1
    assert draws.min() < -0.99


def test_discrete_actions_keep_the_space_start():
    actions = action_set(gym.spaces.Discrete(3, start=-1))
    assert isinstance(actions, DiscreteActions)
    assert actions.to_env(np.array([0]))[0] == -1
    np.testing.assert_array_equal(actions.encode(torch.tensor([2, 0])), [[0, 0, 1], [1, 0, 0]])


def test_grid_exploration_pushes_fully_or_not_at_all():
    actions = BoxActions(gym.spaces.Box(-1, 1, (2,), np.float32), grid=True)
    assert set(np.unique(actions.random(np.random.default_rng(0), 200))) == {-1.0, 0.0, 1.0}


def test_more_levels_give_finer_candidates_with_no_push_first():
    box = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    assert BoxActions(box).candidates[:, 0].tolist() == [0.0, 1.0, -1.0]  # the default, as before levels
    five = BoxActions(box, levels=5)
    assert five.candidates[:, 0].tolist() == [0.0, 0.5, -0.5, 1.0, -1.0]
    assert five.candidate_labels() == ["0", "+0.5a0", "-0.5a0", "+a0", "-a0"]
    assert BoxActions(gym.spaces.Box(-1.0, 1.0, (2,), np.float32), levels=5).n_candidates == 25
    # past three dimensions, no push and each nonzero level along each axis alone, full pushes first
    wide = BoxActions(gym.spaces.Box(-1.0, 1.0, (4,), np.float32), levels=5)
    assert wide.n_candidates == 1 + 4 * 4
    np.testing.assert_array_equal(wide.candidates[:5], np.vstack([np.zeros(4), np.eye(4)]))
    assert set(np.abs(wide.candidates).sum(axis=1).tolist()) == {0.0, 0.5, 1.0}


def test_grid_exploration_draws_from_the_levels():
    box = BoxActions(gym.spaces.Box(-1.0, 1.0, (2,), np.float32), grid=True, levels=5)
    drawn = box.random(np.random.default_rng(0), 400)
    assert set(np.unique(drawn).tolist()) == {-1.0, -0.5, 0.0, 0.5, 1.0}


def test_levels_that_leave_out_no_push_or_are_too_many_are_refused():
    import pytest

    from survive import SurviveConfig

    with pytest.raises(ValueError, match="action_levels=4 is invalid: expected an odd integer >= 3"):
        SurviveConfig(action_levels=4)
    with pytest.raises(ValueError, match="1,331 candidate actions, more than 1,024"):
        BoxActions(gym.spaces.Box(-1.0, 1.0, (3,), np.float32), levels=11)
    assert action_set(gym.spaces.Box(-1.0, 1.0, (1,), np.float32), levels=21).n_candidates == 21
