"""Flat, named tensor groups: what a saved agent's safetensors files hold.

Each part of an agent (a model, a memory, an optimizer) has its own state dict; a saved agent keeps
them side by side in one flat dict, each key prefixed with its part's name (``"danger.network..."``).
An Adam optimizer's state is split the same way: its moment estimates are tensors, its step counts
JSON numbers.
"""

from __future__ import annotations

import torch


def prefixed(group: str, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """{"key": t} -> {"group.key": t}."""
    return {f"{group}.{key}": tensor for key, tensor in tensors.items()}


def unprefixed(tensors: dict[str, torch.Tensor], group: str) -> dict[str, torch.Tensor]:
    """The entries of ``group``, without its prefix (empty when there are none)."""
    start = group + "."
    return {k[len(start) :]: v for k, v in tensors.items() if k.startswith(start)}


def optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """Adam's moment estimates by parameter index: {"3.exp_avg": tensor, ...}."""
    return {
        f"{index}.{name}": value
        for index, state in optimizer.state_dict()["state"].items()
        for name, value in state.items()
        if name != "step"
    }


def optimizer_steps(optimizer: torch.optim.Optimizer) -> dict[str, float]:
    """Adam's step count by parameter index: {"3": 412.0, ...}."""
    return {str(i): float(s["step"]) for i, s in optimizer.state_dict()["state"].items() if "step" in s}


def load_optimizer(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], steps: dict[str, float]) -> None:
    """Inverse of :func:`optimizer_tensors` and :func:`optimizer_steps` (nothing saved: left as it is)."""
    if not tensors:
        return
    state_dict = optimizer.state_dict()
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    for position, entry in state.items():
        entry["step"] = torch.tensor(float(steps[str(position)]))
    state_dict["state"] = state
    optimizer.load_state_dict(state_dict)
