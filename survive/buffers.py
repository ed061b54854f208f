"""Bounded memories: the replay buffer of transitions and the labelled states of the danger model."""

from __future__ import annotations

import numpy as np
import torch


class RingBuffer:
    """Fixed-capacity arrays that overwrite their oldest rows first.

    Args:
        capacity: rows kept.
        shapes: name -> row shape, e.g. {"states": (4,)}; every column is float32 except "actions" (int64).
    """

    def __init__(self, capacity: int, shapes: dict[str, tuple[int, ...]]) -> None:
        self.capacity = capacity
        self.columns = {
            name: np.zeros((capacity, *shape), dtype=np.int64 if name == "actions" else np.float32)
            for name, shape in shapes.items()
        }
        self.cursor = 0  # next row to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def extend(self, **rows: np.ndarray) -> None:
        """Append a batch of rows: every column given, each (n, *shape)."""
        n = len(next(iter(rows.values())))
        if n > self.capacity:  # only the newest rows could survive anyway
            rows = {k: v[-self.capacity :] for k, v in rows.items()}
            n = self.capacity
        index = (self.cursor + np.arange(n)) % self.capacity
        for name, column in self.columns.items():
            column[index] = rows[name]
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def clear(self) -> None:
        self.cursor = self.size = 0

    def view(self, name: str) -> np.ndarray:
        """The filled rows of one column (unordered once the buffer has wrapped)."""
        return self.columns[name][: self.size]

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        """A uniform minibatch with replacement, as tensors: name -> (batch_size, *shape)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        index = torch.randint(self.size, (batch_size,), generator=generator).numpy()
        return {name: torch.from_numpy(column[index]) for name, column in self.columns.items()}

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The filled rows in insertion order, for saving."""
        order = (self.cursor - self.size + np.arange(self.size)) % self.capacity
        return {name: torch.from_numpy(column[order].copy()) for name, column in self.columns.items()}

    def load_state_dict(self, tensors: dict[str, torch.Tensor]) -> None:
        self.clear()
        if len(next(iter(tensors.values()))):
            self.extend(**{name: t.numpy() for name, t in tensors.items()})


class ReplayBuffer(RingBuffer):
    """Transitions <s_t, a_t, s_t+1> of every step (the paper's replay buffer M)."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        super().__init__(capacity, {"states": (obs_dim,), "actions": (), "next_states": (obs_dim,)})


class DangerMemory:
    """Labelled states for the danger model: dangerous heads and safe tails, kept apart for balance.

    Args:
        capacity: rows kept in each of the head and tail memories.
        obs_dim: state dimension.
    """

    def __init__(self, capacity: int, obs_dim: int) -> None:
        self.head = RingBuffer(capacity, {"states": (obs_dim,), "labels": ()})
        self.tail = RingBuffer(capacity, {"states": (obs_dim,), "labels": ()})

    def add(self, states: np.ndarray, labels: np.ndarray, known: np.ndarray) -> None:
        """Store one episode's known states: labels > 0 go to the head, labels == 0 to the tail.

        states: (n, obs_dim); labels, known: (n,) as returned by :func:`survive.labels.danger_labels`.
        """
        dangerous, safe = known & (labels > 0), known & (labels == 0)
        if dangerous.any():
            self.head.extend(states=states[dangerous], labels=labels[dangerous])
        if safe.any():
            self.tail.extend(states=states[safe], labels=labels[safe])

    def clear(self) -> None:
        self.head.clear()
        self.tail.clear()

    @property
    def ready(self) -> bool:
        """True once both a dangerous and a safe state have been seen."""
        return len(self.head) > 0 and len(self.tail) > 0

    def sample(self, batch_size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """A balanced minibatch: (batch_size, obs_dim) states and (batch_size,) labels, half from each."""
        half = batch_size // 2
        head, tail = self.head.sample(half, generator), self.tail.sample(batch_size - half, generator)
        return torch.cat([head["states"], tail["states"]]), torch.cat([head["labels"], tail["labels"]])
