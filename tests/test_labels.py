import numpy as np
import pytest
import torch

from survive.labels import bootstrap_labels, danger_labels


def test_terminated_head_is_discounted_and_tail_is_safe():
    labels, known = danger_labels(10, failed=True, reverse_horizon=3, gamma=0.5)
    # states s_0..s_9, T = 9: head t >= 6 gets 0.5 ** (9 - t), earlier states 0
    np.testing.assert_allclose(labels, [0, 0, 0, 0, 0, 0, 0.125, 0.25, 0.5, 1.0])
    assert known.all()


def test_truncated_episode_has_no_danger_and_unknown_head():
    labels, known = danger_labels(10, failed=False, reverse_horizon=3, gamma=0.5)
    assert (labels == 0).all()
    np.testing.assert_array_equal(known, [True] * 6 + [False] * 4)


def test_episode_shorter_than_horizon_is_all_head():
    labels, known = danger_labels(3, failed=True, reverse_horizon=5, gamma=0.9)
    np.testing.assert_allclose(labels, [0.81, 0.9, 1.0], rtol=1e-6)
    _, known_trunc = danger_labels(3, failed=False, reverse_horizon=5, gamma=0.9)
    assert not known_trunc.any()


def test_empty_episode_is_rejected_and_a_one_state_episode_is_its_own_failure():
    with pytest.raises(ValueError, match="at least one state"):
        danger_labels(0, True, 3, 0.9)
    labels, known = danger_labels(1, True, 3, 0.9)  # the boundary: s_0 is also the failed s_T
    assert labels.tolist() == [1.0]
    assert known.tolist() == [True]


def test_bootstrap_raises_labels_only_where_every_action_is_dangerous():
    labels = torch.tensor([0.0, 0.0, 0.9])
    next_dangers = torch.tensor([[1.0, 0.0, 0.1], [0.8, 1.0, 0.1]])  # (n_actions, batch)
    # state 0: both actions lead to danger; state 1: one action is safe; state 2: its label already exceeds
    torch.testing.assert_close(bootstrap_labels(labels, next_dangers, 0.5), torch.tensor([0.4, 0.0, 0.9]))


def test_an_episode_that_ended_without_failure_is_safe_throughout():
    # a landing (safe_end): every state is known and safe, the head included
    labels, known = danger_labels(10, failed=False, reverse_horizon=3, gamma=0.5, safe_end=True)
    assert known.all()
    assert (labels == 0).all()
    # a failure's labels do not depend on safe_end
    failed = danger_labels(10, failed=True, reverse_horizon=3, gamma=0.5, safe_end=True)
    np.testing.assert_array_equal(failed[0], danger_labels(10, True, 3, 0.5)[0])
