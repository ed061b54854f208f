"""Bounded memories: the replay buffer of transitions and the labelled states of the danger model."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import torch

from survive.models.batches import (
    FAILED,
    GOES_ON,
    DangerBatch,
    OutcomeBatch,
    RewardBatch,
    TransitionBatch,
)


def physical_memory() -> int | None:
    """This machine's physical memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _check_fits(capacity: int, columns: Mapping[str, tuple[tuple[int, ...], Any]], sized_by: str) -> None:
    """A ValueError, before anything is allocated, where ``capacity`` rows of ``columns`` cannot fit in this
    machine's memory at all (a saved agent's edited ``buffer_size`` of 10**12 would ask for 14.6 TiB)."""
    row = sum(int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize for shape, dtype in columns.values())
    need, have = capacity * row, physical_memory()
    if have is not None and need > have:
        raise ValueError(
            f"{sized_by}={capacity:,} rows of {row} bytes need {need / 2**30:,.1f} GiB, more than this machine's "
            f"{have / 2**30:,.1f} GiB of memory; a smaller {sized_by} keeps fewer of the oldest rows"
        )


class RingBuffer:
    """Fixed-capacity arrays that overwrite their oldest rows first.

    Args:
        capacity: rows kept, preallocated (so memory stays flat as it fills).
        columns: name -> (row shape, dtype), e.g. {"states": ((4,), np.float32)}.
        sized_by: the setting that gives the capacity, for the error when it cannot fit in this machine.
    """

    def __init__(
        self, capacity: int, columns: Mapping[str, tuple[tuple[int, ...], Any]], sized_by: str = "capacity"
    ) -> None:
        _check_fits(capacity, columns, sized_by)
        self.capacity = capacity
        self.columns = {name: np.zeros((capacity, *shape), dtype=dtype) for name, (shape, dtype) in columns.items()}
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

    def sample_rows(self, batch_size: int, generator: torch.Generator) -> list[torch.Tensor]:
        """A uniform minibatch with replacement: one (batch_size, *shape) tensor per column, in column order."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        index = torch.randint(self.size, (batch_size,), generator=generator).numpy()
        return [torch.from_numpy(column[index]) for column in self.columns.values()]

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The filled rows in insertion order, for saving."""
        order = (self.cursor - self.size + np.arange(self.size)) % self.capacity
        return {name: torch.from_numpy(column[order].copy()) for name, column in self.columns.items()}

    def load_state_dict(self, tensors: dict[str, torch.Tensor]) -> None:
        """Inverse of :meth:`state_dict`; a missing column or a row of the wrong shape raises a ValueError."""
        missing = sorted(set(self.columns) - set(tensors))
        if missing:
            raise ValueError(f"missing columns {missing}")
        for name, column in self.columns.items():
            if tuple(tensors[name].shape[1:]) != column.shape[1:]:
                raise ValueError(
                    f"column {name!r} has rows of shape {tuple(tensors[name].shape[1:])}, expected {column.shape[1:]}"
                )
        self.clear()
        if len(tensors[next(iter(self.columns))]):
            self.extend(**{name: tensors[name].numpy() for name in self.columns})


class ReplayBuffer(RingBuffer):
    """Transitions <s_t, a_t, s_t+1> of every step (the paper's replay buffer M); with ``rewards`` the
    reward r_t+1 each paid (for the reward-aware objective), with ``outcomes`` what s_t+1 was (for the
    survival value: :meth:`mark_end` sets it on an episode's last transition)."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        action_shape: tuple[int, ...] = (),
        action_dtype: Any = np.int64,
        rewards: bool = False,
        outcomes: bool = False,
    ) -> None:
        columns: dict[str, tuple[tuple[int, ...], Any]] = {
            "states": ((obs_dim,), np.float32),
            "actions": (action_shape, action_dtype),
            "next_states": ((obs_dim,), np.float32),
        }
        if rewards:
            columns["rewards"] = ((), np.float32)
        if outcomes:
            columns["outcomes"] = ((), np.int64)
        super().__init__(capacity, columns, sized_by="buffer_size")

    @property
    def has_rewards(self) -> bool:
        return "rewards" in self.columns

    @property
    def has_outcomes(self) -> bool:
        return "outcomes" in self.columns

    def mark_end(self, outcome: int) -> None:
        """Set the outcome (:data:`FAILED`, :data:`ENDED_SAFELY`, or :data:`GOES_ON` for a truncation) of
        the transition added last: the one that ended its episode."""
        if not self.has_outcomes or not self.size:
            raise ValueError("mark_end needs a buffer made with outcomes=True that holds a transition")
        self.columns["outcomes"][(self.cursor - 1) % self.capacity] = outcome

    def sample_outcomes(self, batch_size: int, failure_share: float, generator: torch.Generator) -> OutcomeBatch:
        """A minibatch for the survival value: ``round(failure_share * batch_size)`` rows drawn from the
        transitions into a failure (when there are any), the rest uniformly; with replacement."""
        if not self.has_outcomes or not self.size:
            raise ValueError("sample_outcomes needs a buffer made with outcomes=True that holds a transition")
        failed = np.flatnonzero(self.view("outcomes") == FAILED)
        n_failed = round(failure_share * batch_size) if len(failed) else 0
        index = torch.randint(self.size, (batch_size,), generator=generator).numpy()
        if n_failed:
            index[:n_failed] = failed[torch.randint(len(failed), (n_failed,), generator=generator).numpy()]
        states, next_states, outcomes = (self.columns[k][index] for k in ("states", "next_states", "outcomes"))
        return OutcomeBatch(torch.from_numpy(states), torch.from_numpy(next_states), torch.from_numpy(outcomes))

    def add(self, state: np.ndarray, action: Any, next_state: np.ndarray, reward: float = 0.0) -> None:
        """Store one transition: state, next_state (obs_dim,); action internal (an int, or (d,) floats);
        reward kept only by a buffer made with ``rewards``; its outcome starts as :data:`GOES_ON`."""
        rows: dict[str, np.ndarray] = dict(states=state[None], actions=np.array([action]), next_states=next_state[None])
        if self.has_rewards:
            rows["rewards"] = np.array([reward], dtype=np.float32)
        if self.has_outcomes:
            rows["outcomes"] = np.array([GOES_ON])
        self.extend(**rows)

    def sample(self, batch_size: int, generator: torch.Generator) -> TransitionBatch:
        """A uniform minibatch of transitions, with replacement."""
        return TransitionBatch(*self.sample_rows(batch_size, generator)[:3])

    def sample_rewarded(self, batch_size: int, generator: torch.Generator) -> RewardBatch:
        """A uniform minibatch of transitions and their rewards, with replacement (a buffer with ``rewards``)."""
        if not self.has_rewards:
            raise ValueError("this replay buffer keeps no rewards (make it with rewards=True)")
        return RewardBatch(*self.sample_rows(batch_size, generator)[:4])


class DangerMemory:
    """Labelled states for the danger model: dangerous and safe states kept apart, sampled half and half.

    The dangerous states are the head of each failed episode (its last H_r + 1 states, label > 0); the
    safe ones its tail and the early states of survived episodes (label 0). Balance matters because
    failures are rare: most of what the agent sees is safe.

    Args:
        capacity: rows kept in each of the two memories.
        obs_dim: state dimension.
    """

    def __init__(self, capacity: int, obs_dim: int) -> None:
        columns = {"states": ((obs_dim,), np.float32), "labels": ((), np.float32)}
        self.dangerous = RingBuffer(capacity, columns, sized_by="danger_memory_size")
        self.safe = RingBuffer(capacity, columns, sized_by="danger_memory_size")

    def add(self, states: np.ndarray, labels: np.ndarray, known: np.ndarray) -> None:
        """Store one episode's known states: labels > 0 are dangerous, labels == 0 safe.

        states: (n, obs_dim); labels, known: (n,) as returned by :func:`survive.labels.danger_labels`.
        """
        dangerous, safe = known & (labels > 0), known & (labels == 0)
        if dangerous.any():
            self.dangerous.extend(states=states[dangerous], labels=labels[dangerous])
        if safe.any():
            self.safe.extend(states=states[safe], labels=labels[safe])

    def clear(self) -> None:
        self.dangerous.clear()
        self.safe.clear()

    @property
    def ready(self) -> bool:
        """True once both a dangerous and a safe state have been seen."""
        return len(self.dangerous) > 0 and len(self.safe) > 0

    def labelled(self) -> tuple[np.ndarray, np.ndarray]:
        """Every stored state and its label, dangerous first: (n, obs_dim), (n,)."""
        parts = (self.dangerous, self.safe)
        return (
            np.concatenate([p.view("states") for p in parts]),
            np.concatenate([p.view("labels") for p in parts]),
        )

    def sample(self, batch_size: int, generator: torch.Generator) -> DangerBatch:
        """A balanced minibatch: half dangerous, half safe."""
        half = batch_size // 2
        dangerous = self.dangerous.sample_rows(half, generator)
        safe = self.safe.sample_rows(batch_size - half, generator)
        return DangerBatch(*(torch.cat([d, s]) for d, s in zip(dangerous, safe)))


class ChoiceMemory(RingBuffer):
    """The planner's most recent decisions, for the amortized policy (``amortized``): states (obs_dim,)
    float32 and the candidate index the planner chose there (before any exploration replaced it)."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        columns = {"states": ((obs_dim,), np.float32), "choices": ((), np.int64)}
        super().__init__(capacity, columns, sized_by="amortized_memory_size")

    def add(self, states: np.ndarray, choices: np.ndarray) -> None:
        """Store decisions: states (n, obs_dim), choices (n,) candidate indices."""
        self.extend(states=states, choices=np.asarray(choices, dtype=np.int64).reshape(-1))

    def sample(self, batch_size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """A uniform minibatch with replacement: states (batch, obs_dim), choices (batch,)."""
        states, choices = self.sample_rows(batch_size, generator)
        return states, choices


class Memories(NamedTuple):
    """An agent's memories as the samplers its models train on (:class:`survive.models.batches.TrainingData`):
    the replay buffer, the danger memory and (``amortized``) the planner's decisions."""

    replay: ReplayBuffer
    danger_memory: DangerMemory
    choices: ChoiceMemory | None = None

    def replay_column(self, name: str) -> np.ndarray:
        return self.replay.view(name)

    def transitions(self, batch_size: int, generator: torch.Generator) -> TransitionBatch:
        return self.replay.sample(batch_size, generator)

    def rewarded(self, batch_size: int, generator: torch.Generator) -> RewardBatch:
        return self.replay.sample_rewarded(batch_size, generator)

    @property
    def labelled_ready(self) -> bool:
        return self.danger_memory.ready

    def labelled(self, batch_size: int, generator: torch.Generator) -> DangerBatch:
        return self.danger_memory.sample(batch_size, generator)

    def outcomes(self, batch_size: int, failure_share: float, generator: torch.Generator) -> OutcomeBatch:
        return self.replay.sample_outcomes(batch_size, failure_share, generator)

    def decision_states(self) -> np.ndarray:
        if self.choices is None:
            return np.zeros((0, self.replay.columns["states"].shape[1]), np.float32)
        return self.choices.view("states")

    def decisions(self, batch_size: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        if self.choices is None:
            raise ValueError("these memories keep no planner decisions (the agent needs amortized=True)")
        return self.choices.sample(batch_size, generator)
