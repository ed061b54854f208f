"""Gradient steps compiled with numba: the transition models' and the danger map's training, many Adam
steps in one call instead of a dozen PyTorch calls (forward, backward, optimizer) per step.

A CartPole-v1 run took about half of its training seconds in gradient steps on minibatches of 128 rows
through networks of 64 hidden units (benchmarks/README.md, round 14): PyTorch's cost per call, not the
arithmetic, set their time, as NumPy's did the planner's. These loops run one minibatch row after
another through its network of one hidden layer (the default; other depths keep PyTorch), sum the
gradient of the mean loss over the minibatch, and take PyTorch's Adam step (its formula, moments and step
counts, kept in the optimizer's own state, so saving, loading and PyTorch's own steps go on from them).

The minibatches are drawn beforehand by the same calls in the same order as PyTorch's loop draws them,
so both train on the same rows; their sums run in another order (float32 rounding), and training, which
amplifies differences, then drifts apart: results match PyTorch's in distribution, not bit for bit
(tests compare single steps and short fits). ``SurviveConfig.compiled_training=False`` keeps PyTorch.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from numba import njit

from survive.models.batches import TrainingData
from survive.models.compiled import REASSOCIATE
from survive.models.danger import DangerModel
from survive.models.stacked import StackedMLP
from survive.models.transition import TransitionModel


class CompiledAdam:
    """A :class:`StackedMLP` of one hidden layer and its Adam optimizer, as arrays the kernels update in
    place: the parameters' and moments' NumPy views of the tensors themselves.

    Args:
        network: the network (its parameters are the optimizer's, in order).
        optimizer: a plain Adam over exactly those parameters (see :func:`compilable`).
    """

    def __init__(self, network: StackedMLP, optimizer: torch.optim.Optimizer) -> None:
        params = [network.weights[0], network.biases[0], network.weights[1], network.biases[1]]
        group = optimizer.param_groups[0]
        self.lr, (self.beta1, self.beta2), self.eps = float(group["lr"]), group["betas"], float(group["eps"])
        self.states = []
        for p in params:
            state = optimizer.state[p]
            if not state:  # what Adam's first step would make
                state["step"] = torch.tensor(0.0)
                state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            self.states.append(state)
        self.arrays = tuple(p.data.numpy() for p in params)
        self.first = tuple(s["exp_avg"].numpy() for s in self.states)
        self.second = tuple(s["exp_avg_sq"].numpy() for s in self.states)
        self.step = float(self.states[0]["step"])

    def hyper(self) -> np.ndarray:
        """lr, beta1, beta2, eps and the step count before this call's steps, as the kernels take them."""
        return np.array([self.lr, self.beta1, self.beta2, self.eps, self.step], dtype=np.float64)

    def run(self, kernel: Callable[..., np.ndarray], *inputs: object) -> np.ndarray:
        """``kernel(*inputs, weights..., first moments..., second moments..., hyper)``: its losses (steps,)."""
        return kernel(*inputs, *self.arrays, *self.first, *self.second, self.hyper())

    def advance(self, steps: int) -> None:
        """Count ``steps`` more Adam steps on every parameter, as PyTorch's own step would."""
        self.step += steps
        for state in self.states:
            state["step"].fill_(self.step)


def compilable(network: StackedMLP, optimizer: torch.optim.Optimizer) -> bool:
    """Whether the kernels can train ``network`` with ``optimizer``: one hidden layer, float32, contiguous,
    and a plain Adam (one group over exactly its parameters, no weight decay, amsgrad, maximize)."""
    if len(network.weights) != 2 or not isinstance(optimizer, torch.optim.Adam):
        return False
    if len(optimizer.param_groups) != 1:
        return False
    group = optimizer.param_groups[0]
    params = [network.weights[0], network.biases[0], network.weights[1], network.biases[1]]
    if len(group["params"]) != len(params) or {id(p) for p in group["params"]} != {id(p) for p in params}:
        return False
    plain = not group["weight_decay"] and not group["amsgrad"] and not group["maximize"]
    plain = plain and not group.get("decoupled_weight_decay", False) and not isinstance(group["lr"], torch.Tensor)
    return plain and all(p.dtype == torch.float32 and p.is_contiguous() and p.device.type == "cpu" for p in params)


@njit(cache=True)
def _adam(param, grad, first, second, hyper, t):
    """One Adam step (PyTorch's formula, step count t) on flat float32 views."""
    lr, beta1, beta2, eps = hyper[0], hyper[1], hyper[2], hyper[3]
    step_size = lr / (1.0 - beta1**t)
    correction = math.sqrt(1.0 - beta2**t)
    for i in range(param.shape[0]):
        g = grad[i]
        first[i] += (1.0 - beta1) * (g - first[i])
        second[i] = beta2 * second[i] + (1.0 - beta2) * g * g
        param[i] -= step_size * first[i] / (math.sqrt(second[i]) / correction + eps)


@njit(cache=True)
def _adam_all(w1, b1, w2, b2, g1, gb1, g2, gb2, m1, mb1, m2, mb2, v1, vb1, v2, vb2, hyper, t):
    _adam(w1.reshape(-1), g1.reshape(-1), m1.reshape(-1), v1.reshape(-1), hyper, t)
    _adam(b1.reshape(-1), gb1.reshape(-1), mb1.reshape(-1), vb1.reshape(-1), hyper, t)
    _adam(w2.reshape(-1), g2.reshape(-1), m2.reshape(-1), v2.reshape(-1), hyper, t)
    _adam(b2.reshape(-1), gb2.reshape(-1), mb2.reshape(-1), vb2.reshape(-1), hyper, t)


@njit(cache=True)
def _zero(g1, gb1, g2, gb2):
    g1[:] = 0.0
    gb1[:] = 0.0
    g2[:] = 0.0
    gb2[:] = 0.0


@njit(cache=True, fastmath=REASSOCIATE)
def _forward(x, s, r, w1, b1, w2, b2, member, hidden, out):
    """hidden (h,) = relu(b1 + x[s, r] w1), out (o,) = b2 + hidden w2, through member ``member``."""
    n_in, n_hidden, n_out = w1.shape[1], w1.shape[2], w2.shape[2]
    for j in range(n_hidden):
        hidden[j] = b1[member, 0, j]
    for i in range(n_in):
        xi = x[s, r, i]
        for j in range(n_hidden):
            hidden[j] += xi * w1[member, i, j]
    for j in range(n_hidden):
        hidden[j] = max(hidden[j], np.float32(0.0))
    for k in range(n_out):
        total = np.float32(0.0)
        for j in range(n_hidden):
            total += hidden[j] * w2[member, j, k]
        out[k] = b2[member, 0, k] + total


@njit(cache=True, fastmath=REASSOCIATE)
def _backward(x, s, r, w2, member, hidden, d_out, d_hidden, g1, gb1, g2, gb2):
    """Add one row's gradients, given d loss / d out (o,), to the member's gradient sums."""
    n_in, n_hidden, n_out = g1.shape[1], g1.shape[2], g2.shape[2]
    for k in range(n_out):
        gb2[member, 0, k] += d_out[k]
    for j in range(n_hidden):
        total = np.float32(0.0)
        for k in range(n_out):
            g2[member, j, k] += hidden[j] * d_out[k]
            total += w2[member, j, k] * d_out[k]
        d_hidden[j] = total if hidden[j] > 0.0 else np.float32(0.0)  # ReLU passes none where it cut
    for j in range(n_hidden):
        gb1[member, 0, j] += d_hidden[j]
    for i in range(n_in):
        xi = x[s, r, i]
        for j in range(n_hidden):
            g1[member, i, j] += xi * d_hidden[j]


@njit(cache=True)
def fit_squared_error(x, members, targets, w1, b1, w2, b2, m1, mb1, m2, mb2, v1, vb1, v2, vb2, hyper):
    """Adam steps on the mean squared error of each row's member against its target.

    x (steps, batch, in), members (steps, batch) int64, targets (steps, batch, out): one minibatch a step.
    Weights w1 (members, in, h), b1 (members, 1, h), w2 (members, h, out), b2 (members, 1, out), and
    Adam's first (m*) and second (v*) moments of each, updated in place. Returns each step's loss (steps,).
    """
    steps, batch, n_out = x.shape[0], x.shape[1], w2.shape[2]
    g1, gb1, g2, gb2 = np.empty_like(w1), np.empty_like(b1), np.empty_like(w2), np.empty_like(b2)
    hidden, d_hidden = np.empty(w1.shape[2], np.float32), np.empty(w1.shape[2], np.float32)
    out = np.empty(n_out, np.float32)
    d_out = np.empty(n_out, np.float32)
    losses = np.empty(steps)
    scale = 2.0 / (batch * n_out)
    for s in range(steps):
        _zero(g1, gb1, g2, gb2)
        total = 0.0
        for r in range(batch):
            member = members[s, r]
            _forward(x, s, r, w1, b1, w2, b2, member, hidden, out)
            for k in range(n_out):
                error = out[k] - targets[s, r, k]
                total += error * error
                d_out[k] = scale * error
            _backward(x, s, r, w2, member, hidden, d_out, d_hidden, g1, gb1, g2, gb2)
        losses[s] = total / (batch * n_out)
        _adam_all(w1, b1, w2, b2, g1, gb1, g2, gb2, m1, mb1, m2, mb2, v1, vb1, v2, vb2, hyper, hyper[4] + s + 1)
    return losses


@njit(cache=True)
def fit_cross_entropy(x, labels, next_x, gamma, w1, b1, w2, b2, m1, mb1, m2, mb2, v1, vb1, v2, vb2, hyper):
    """Adam steps on binary cross-entropy of a one-logit network (the danger map) against soft labels,
    each label first raised to gamma * min over candidates of the network's own danger at the row's
    predicted next states (``danger_bootstrap``; no candidates: the labels as they are).

    x (steps, batch, in), labels (steps, batch), next_x (steps, candidates, batch, in), all normalized as
    the network sees them. Weights and moments as :func:`fit_squared_error`'s, one member, one output.
    Returns each step's loss (steps,).
    """
    steps, batch, n_candidates = x.shape[0], x.shape[1], next_x.shape[1]
    g1, gb1, g2, gb2 = np.empty_like(w1), np.empty_like(b1), np.empty_like(w2), np.empty_like(b2)
    hidden, d_hidden = np.empty(w1.shape[2], np.float32), np.empty(w1.shape[2], np.float32)
    out = np.empty(1, np.float32)
    d_out = np.empty(1, np.float32)
    targets = np.empty(batch, np.float32)
    losses = np.empty(steps)
    for s in range(steps):
        for r in range(batch):  # the targets from the weights before this step, as PyTorch's no_grad pass
            target = labels[s, r]
            if n_candidates:
                lowest = np.float32(np.inf)
                for c in range(n_candidates):
                    _forward(next_x[s], c, r, w1, b1, w2, b2, 0, hidden, out)
                    danger = np.float32(1.0) / (np.float32(1.0) + np.exp(-out[0]))
                    lowest = min(lowest, danger)
                target = max(target, np.float32(gamma) * lowest)
            targets[r] = target
        _zero(g1, gb1, g2, gb2)
        total = 0.0
        for r in range(batch):
            _forward(x, s, r, w1, b1, w2, b2, 0, hidden, out)
            z, y = out[0], targets[r]
            total += max(z, 0.0) - z * y + math.log1p(math.exp(-abs(z)))
            d_out[0] = (1.0 / (1.0 + math.exp(-z)) - y) / batch
            _backward(x, s, r, w2, 0, hidden, d_out, d_hidden, g1, gb1, g2, gb2)
        losses[s] = total / batch
        _adam_all(w1, b1, w2, b2, g1, gb1, g2, gb2, m1, mb1, m2, mb2, v1, vb1, v2, vb2, hyper, hyper[4] + s + 1)
    return losses


CHUNK_FLOATS = 4_000_000
"""At most this many floats of drawn minibatches (16 MB) are prepared at once: the steps run in chunks."""


def _in_chunks(adam: CompiledAdam, steps: int, floats_per_step: int, chunk: Callable[[int], np.ndarray]) -> float:
    """Run ``steps`` compiled steps in chunks of at most :data:`CHUNK_FLOATS` prepared floats;
    ``chunk(n)`` draws and trains n steps and returns their losses. Returns the mean loss."""
    per_chunk = max(1, CHUNK_FLOATS // max(1, floats_per_step))
    total, done = 0.0, 0
    while done < steps:
        n = min(per_chunk, steps - done)
        total += float(chunk(n).sum())
        adam.advance(n)
        done += n
    return total / steps


def _array(tensor: torch.Tensor, shape: tuple[int, ...]) -> np.ndarray:
    return np.ascontiguousarray(tensor.detach().reshape(shape).numpy())


def fit_transitions(
    model: TransitionModel,
    optimizer: torch.optim.Optimizer,
    data: TrainingData,
    steps: int,
    batch_size: int,
    generator: torch.Generator,
) -> float:
    """``steps`` Adam steps of the transition model on fresh minibatches of its transitions, drawn as
    PyTorch's loop draws them; returns the mean loss (what ``model.loss`` would have averaged)."""
    adam = CompiledAdam(model.mlp, optimizer)
    n_in, n_out = model.mlp.weights[0].shape[1], model.mlp.weights[1].shape[2]

    def chunk(n: int) -> np.ndarray:
        drawn = [data.transitions(batch_size, generator) for _ in range(n)]
        states, actions, next_states = (torch.cat(column) for column in zip(*drawn))
        with torch.no_grad():
            x, members, targets = model.training_rows(states, actions, next_states)
        return adam.run(
            fit_squared_error,
            _array(x, (n, batch_size, n_in)),
            _array(members, (n, batch_size)),
            _array(targets, (n, batch_size, n_out)),
        )

    return _in_chunks(adam, steps, batch_size * (n_in + n_out + 1), chunk)


def fit_danger(
    danger: DangerModel,
    optimizer: torch.optim.Optimizer,
    data: TrainingData,
    steps: int,
    batch_size: int,
    generator: torch.Generator,
    bootstrap: TransitionModel | None,
    gamma: float,
) -> float:
    """``steps`` Adam steps of the danger map on fresh labelled minibatches, each label raised by the
    one-step backup through ``bootstrap``'s predicted next states (None: no backup); returns the mean loss."""
    adam = CompiledAdam(danger.network, optimizer)
    obs_dim = danger.network.weights[0].shape[1]
    candidates = 0 if bootstrap is None else bootstrap.n_candidates

    def chunk(n: int) -> np.ndarray:
        drawn = [data.labelled(batch_size, generator) for _ in range(n)]
        states, labels = (torch.cat(column) for column in zip(*drawn))
        with torch.no_grad():
            x = danger.normalizer.normalize(states)
            if bootstrap is None:
                next_x = torch.zeros(n, 0, batch_size, obs_dim)
            else:  # (candidates, n * batch, obs_dim) -> (n, candidates, batch, obs_dim)
                ahead = danger.normalizer.normalize(bootstrap.predict_all(states))
                next_x = ahead.reshape(candidates, n, batch_size, obs_dim).transpose(0, 1)
        return adam.run(
            fit_cross_entropy,
            _array(x, (n, batch_size, obs_dim)),
            _array(labels, (n, batch_size)),
            _array(next_x, (n, candidates, batch_size, obs_dim)),
            gamma,
        )

    return _in_chunks(adam, steps, batch_size * (obs_dim * (candidates + 1) + 1), chunk)
