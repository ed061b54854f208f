"""Per-dimension standardization whose statistics are buffers, so they are saved with the weights."""

from __future__ import annotations

import torch
from torch import nn


class Normalizer(nn.Module):
    """x -> (x - mean) / std, with mean and std fitted to data and stored in the state dict.

    Args:
        dim: feature dimension.
        min_std: floor on std, so a constant feature does not blow up.
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int, min_std: float = 1e-4) -> None:
        super().__init__()
        self.min_std = min_std
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, data: torch.Tensor) -> None:
        """Set the statistics from data: (n, dim)."""
        self.mean.copy_(data.mean(dim=0))
        if len(data) > 1:
            self.std.copy_(data.std(dim=0, unbiased=False).clamp_min(self.min_std))
        else:
            self.std.fill_(1.0)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean
