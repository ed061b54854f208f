"""The danger map D(s) in [0, 1]: one network over states (and, as the survival value, an ensemble of them)."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from survive.models.normalizer import Normalizer
from survive.models.stacked import StackedMLP


class DangerModel(nn.Module):
    """D(s) = sigmoid(MLP(normalized s)), trained by cross-entropy on soft danger labels.

    The last layer starts at zero weights and a bias of logit(prior), so before any failure every
    state has the same small danger: the paper's optimistic view that all states are safe until
    shown otherwise (and ties between actions are then broken at random).

    With ``members`` > 1 (the survival value's ``value_ensemble``) it is that many independently
    initialized networks in one batched layer, all on the same minibatches, each against targets of its
    own: where the data has been they agree, elsewhere they disagree, and planners read the disagreement
    as ``plan_ensemble`` says (:meth:`survive.models.snapshot.PerActionSnapshot.value_logits`).

    Args:
        obs_dim: state dimension.
        hidden: hidden widths.
        prior: the danger the untrained model predicts everywhere, in (0, 1).
        generator: source of the initial weights.
        members: networks of the ensemble (1: one network).
    """

    def __init__(
        self, obs_dim: int, hidden: tuple[int, ...], prior: float, generator: torch.Generator, members: int = 1
    ) -> None:
        super().__init__()
        self.members = members
        self.normalizer = Normalizer(obs_dim)
        self.network = StackedMLP(members, obs_dim, 1, hidden, generator)
        with torch.no_grad():
            self.network.weights[-1].zero_()
            self.network.biases[-1].fill_(math.log(prior / (1 - prior)))

    def member_logits(self, states: torch.Tensor) -> torch.Tensor:
        """(batch, obs_dim) -> (members, batch) every member's pre-sigmoid danger."""
        x = self.normalizer.normalize(states).unsqueeze(0).expand(self.members, -1, -1)
        return self.network(x)[..., 0]

    def logits(self, states: torch.Tensor) -> torch.Tensor:
        """(batch, obs_dim) -> (batch,) pre-sigmoid danger (the members' mean logit)."""
        if self.members == 1:
            return self.network(self.normalizer.normalize(states).unsqueeze(0))[0, :, 0]
        return self.member_logits(states).mean(dim=0)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """(batch, obs_dim) -> (batch,) danger in [0, 1]."""
        return torch.sigmoid(self.logits(states))

    def loss(self, states: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        """Binary cross-entropy against soft labels in [0, 1]: (batch, obs_dim), and (batch,) for every
        member or (members, batch), each member's own."""
        if self.members == 1 and labels.ndim == 1:
            return F.binary_cross_entropy_with_logits(self.logits(states), labels)
        logits = self.member_logits(states)
        return F.binary_cross_entropy_with_logits(logits, labels.expand_as(logits))
