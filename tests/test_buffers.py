import numpy as np
import pytest
import torch

from survive.buffers import DangerMemory, ReplayBuffer, RingBuffer


def test_ring_buffer_overwrites_oldest_and_keeps_order_in_state_dict():
    buffer = RingBuffer(4, {"states": ((2,), np.float32), "labels": ((), np.float32)})
    for start in (0, 3):
        rows = np.arange(start, start + 3, dtype=np.float32)
        buffer.extend(states=np.stack([rows, rows], axis=1), labels=rows)
    assert len(buffer) == 4
    np.testing.assert_array_equal(buffer.state_dict()["labels"].numpy(), [2, 3, 4, 5])


def test_ring_buffer_batch_larger_than_capacity_keeps_newest():
    buffer = RingBuffer(3, {"labels": ((), np.float32)})
    buffer.extend(labels=np.arange(10, dtype=np.float32))
    np.testing.assert_array_equal(np.sort(buffer.view("labels")), [7, 8, 9])


def test_state_dict_round_trip():
    buffer = ReplayBuffer(5, 2)
    buffer.extend(states=np.ones((7, 2)), actions=np.arange(7), next_states=np.zeros((7, 2)))
    copy = ReplayBuffer(5, 2)
    copy.load_state_dict(buffer.state_dict())
    for name in ("states", "actions", "next_states"):
        np.testing.assert_array_equal(copy.state_dict()[name], buffer.state_dict()[name])
    assert copy.columns["actions"].dtype == np.int64


def test_sample_is_reproducible_and_rejects_empty():
    buffer = ReplayBuffer(10, 2)
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(4, torch.Generator().manual_seed(0))
    buffer.extend(states=np.arange(20.0).reshape(10, 2), actions=np.arange(10), next_states=np.zeros((10, 2)))
    a = buffer.sample(8, torch.Generator().manual_seed(1))
    b = buffer.sample(8, torch.Generator().manual_seed(1))
    assert torch.equal(a.actions, b.actions)
    assert a.states.shape == (8, 2)
    assert a.actions.dtype == torch.int64


def test_danger_memory_splits_dangerous_and_safe_and_samples_balanced():
    memory = DangerMemory(100, 1)
    states = np.arange(10, dtype=np.float32)[:, None]
    labels = np.array([0, 0, 0, 0, 0, 0, 0, 0.5, 0.7, 1.0], dtype=np.float32)
    known = np.array([True] * 9 + [False])  # the last state unknown: stored nowhere
    memory.add(states, labels, known)
    assert (len(memory.dangerous), len(memory.safe)) == (2, 7)
    all_states, all_labels = memory.labelled()
    assert all_states[:2, 0].tolist() == [7.0, 8.0]
    assert np.allclose(all_labels, [0.5, 0.7] + [0.0] * 7)
    batch_states, batch_labels = memory.sample(10, torch.Generator().manual_seed(0))
    assert (batch_labels[:5] > 0).all()
    assert (batch_labels[5:] == 0).all()
    assert set(batch_states[:5, 0].tolist()) <= {7.0, 8.0}


def test_danger_memory_not_ready_without_a_failure():
    memory = DangerMemory(10, 1)
    memory.add(np.zeros((5, 1), np.float32), np.zeros(5, np.float32), np.ones(5, bool))
    assert not memory.ready


def test_loading_rows_of_the_wrong_shape_or_a_missing_column_is_refused_and_says_which():
    buffer = ReplayBuffer(5, 2)
    good = ReplayBuffer(5, 2)
    good.extend(states=np.ones((3, 2)), actions=np.arange(3), next_states=np.zeros((3, 2)))
    tensors = good.state_dict()
    for width in (3, 1):  # wider or narrower
        with pytest.raises(ValueError, match=rf"column 'next_states' has rows of shape \({width},\), expected \(2,\)"):
            buffer.load_state_dict({**tensors, "next_states": torch.zeros(3, width)})
    with pytest.raises(ValueError, match=r"missing columns \['actions'\]"):
        buffer.load_state_dict({k: v for k, v in tensors.items() if k != "actions"})
    assert len(buffer) == 0  # nothing half-loaded


@pytest.mark.parametrize("batch_size", [10, 11])
def test_a_danger_batch_is_half_dangerous_and_the_rest_safe(batch_size):
    memory = DangerMemory(100, 1)
    labels = np.array([0.0] * 6 + [0.5, 1.0], dtype=np.float32)
    memory.add(np.arange(8, dtype=np.float32)[:, None], labels, np.ones(8, bool))
    _, batch_labels = memory.sample(batch_size, torch.Generator().manual_seed(0))
    half = batch_size // 2
    assert len(batch_labels) == batch_size
    assert (batch_labels[:half] > 0).all()
    assert (batch_labels[half:] == 0).all()


def test_the_danger_memory_is_ready_once_it_holds_one_dangerous_and_one_safe_state():
    memory = DangerMemory(10, 1)
    memory.add(np.zeros((1, 1), np.float32), np.array([0.9], np.float32), np.ones(1, bool))
    assert not memory.ready  # dangerous only: nothing safe to balance it with
    memory.add(np.ones((1, 1), np.float32), np.zeros(1, np.float32), np.ones(1, bool))
    assert memory.ready


def test_a_saved_buffer_with_a_column_this_version_does_not_use_still_loads():
    old = ReplayBuffer(5, 2)
    old.extend(states=np.ones((3, 2)), actions=np.arange(3), next_states=np.zeros((3, 2)))
    buffer = ReplayBuffer(5, 2)
    buffer.load_state_dict({**old.state_dict(), "rewards": torch.zeros(3)})
    assert len(buffer) == 3
    assert buffer.view("actions").tolist() == [0, 1, 2]


def test_the_choice_memory_keeps_each_decision_with_its_state():
    import torch

    from survive.buffers import ChoiceMemory

    memory = ChoiceMemory(3, 2)
    memory.add(np.array([[0.0, 1.0], [2.0, 3.0]], np.float32), np.array([[1], [0]]))  # (n, 1) plans' first actions
    memory.add(np.array([[4.0, 5.0], [6.0, 7.0]], np.float32), np.array([1, 1]))
    assert len(memory) == 3  # the oldest went
    assert memory.view("choices").tolist() == [1, 0, 1]  # rows in ring order: the newest wrote over the oldest
    states, choices = memory.sample(64, torch.Generator().manual_seed(0))
    assert states.shape == (64, 2)
    assert set(choices.tolist()) <= {0, 1}
    assert all({(2.0, 0), (4.0, 1), (6.0, 1)} >= {(float(s[0]), int(c))} for s, c in zip(states, choices))
