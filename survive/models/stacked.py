"""Several MLPs of the same shape whose weights are stacked, so all of them run in one batched matmul."""

from __future__ import annotations

import math

import torch
from torch import nn


class StackedMLP(nn.Module):
    """`members` independent MLPs: (members, batch, in_dim) -> (members, batch, out_dim).

    Args:
        members: number of independent networks (one per action for the transition models).
        in_dim, out_dim: input and output widths.
        hidden: hidden layer widths, ReLU between layers, none after the last.
        generator: the source of the initial weights (PyTorch's default uniform fan-in init).
    """

    def __init__(
        self, members: int, in_dim: int, out_dim: int, hidden: tuple[int, ...], generator: torch.Generator
    ) -> None:
        super().__init__()
        widths = (in_dim, *hidden, out_dim)
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(widths, widths[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            weight = (torch.rand(members, fan_in, fan_out, generator=generator) * 2 - 1) * bound
            bias = (torch.rand(members, 1, fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(bias, x, weight)
            if i < last:
                x = torch.relu(x)
        return x
