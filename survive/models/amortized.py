"""The amortized planner: a policy network trained on the planner's own decisions (``amortized``).

Planning costs a few hundred small matmuls per decision; this network costs two. It learns, by
cross-entropy, which candidate action the planner chose in each state it planned in, so that where it
is sure (``plan_amortized_confidence``) ``predict`` can act on it alone and plan only where it is not.
The planner stays the teacher and the fallback (POPLIN's and TD-MPC's policy prior, here used to skip
the plan rather than to seed it).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class AmortizedPolicy(nn.Module):
    """pi(a | s) = softmax(MLP(normalized s)) over the candidate actions.

    Args:
        obs_dim: state dimension.
        n_candidates: the actions it chooses among (every action of a discrete space).
        hidden: hidden widths.
        generator: source of the initial weights.
    """

    def __init__(self, obs_dim: int, n_candidates: int, hidden: tuple[int, ...], generator: torch.Generator) -> None:
        super().__init__()
        self.normalizer = Normalizer(obs_dim)
        self.network = StackedMLP(1, obs_dim, n_candidates, hidden, generator)

    def logits(self, states: torch.Tensor) -> torch.Tensor:
        """(batch, obs_dim) -> (batch, n_candidates) unnormalized log-probabilities."""
        return self.network(self.normalizer.normalize(states).unsqueeze(0))[0]

    def loss(self, states: torch.Tensor, choices: torch.Tensor) -> torch.Tensor:
        """Cross-entropy against the planner's choices: (batch, obs_dim), (batch,) int64 candidate indices."""
        return F.cross_entropy(self.logits(states), choices)
