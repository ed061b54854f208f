"""Reverse-horizon credit assignment: which states of an episode are dangerous (paper Eq. 7)."""

from __future__ import annotations

import numpy as np
import torch


def danger_labels(
    n_states: int, failed: bool, reverse_horizon: int, gamma: float, safe_end: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Label the states s_0..s_T of one episode, T = n_states - 1 (s_T is the last observation).

    A failed episode gives the head, t >= T - H_r, the danger gamma**(T - t) (1 at the last state),
    and the tail, t < T - H_r, danger 0. An episode that did not fail is safe in its tail as well; its
    head is safe too when ``safe_end`` (it ended in a known non-failure, such as a landing), and
    otherwise unknown (a time limit cut it short, and nothing says what would have followed), so it
    gets no label at all.

    Returns:
        labels: (n_states,) float32, the danger of each state (0 where unknown).
        known: (n_states,) bool, False for the states that must not be trained on.
    """
    if n_states < 1:
        raise ValueError(f"an episode has at least one state, got n_states={n_states}")
    steps_to_end = np.arange(n_states - 1, -1, -1)  # T - t
    head = steps_to_end <= reverse_horizon
    labels = np.zeros(n_states, dtype=np.float32)
    if failed:
        labels[head] = gamma ** steps_to_end[head]
    known = np.ones(n_states, dtype=bool) if failed or safe_end else ~head
    return labels, known


def bootstrap_labels(labels: torch.Tensor, next_dangers: torch.Tensor, gamma: float) -> torch.Tensor:
    """Raise labels to the one-step backup of Eq. 7: D(s) >= gamma * min_a D(s'_a).

    A state from which every action leads somewhere dangerous is itself dangerous, even when the
    episodes put it more than H_r steps before a failure (a cart running fast towards the edge).
    labels: (batch,); next_dangers: (n_candidates, batch), the danger of each candidate action's predicted next state.
    """
    return torch.maximum(labels, gamma * next_dangers.amin(dim=0))
