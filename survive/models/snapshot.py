"""A NumPy copy of the trained models for fast planning.

Planning rolls hundreds of action sequences through the transition models at every step, and at
this size PyTorch's per-operation overhead, not arithmetic, sets the latency. The snapshot folds the
normalizers into the first and last layers and runs the same networks as a few NumPy matmuls; it is
rebuilt whenever the models are trained (tests check it equals the PyTorch models).

Both snapshots provide the planner's :class:`survive.planning.WorldModel`: ``n_candidates``,
``candidates`` (the action-conditioned model's action inputs; None for the per-action one),
``next_states_all`` over the candidate actions, ``rollout`` of int sequences (indices into the
candidates) or, for the action-conditioned model, of internal float actions (batch, horizon, d),
``danger_logits``, ``value_logits`` and ``policy_logits`` (None without a survival value or an amortized
policy), and ``reward`` (a :class:`RewardSnapshot` for the reward objective, else None).
"""

from __future__ import annotations

import copy
from typing import Any, Self

import numpy as np
import torch

from survive.models import compiled
from survive.models.amortized import AmortizedPolicy
from survive.models.danger import DangerModel
from survive.models.ensemble import EnsembleSnapshot
from survive.models.logits import sigmoid
from survive.models.normalizer import Normalizer
from survive.models.reward import RewardModel
from survive.models.stacked import StackedMLP
from survive.models.transition import ConditionedTransitionModel, PerActionTransitionModel, TransitionModel

# the ufunc np.clip calls, called directly: its Python wrappers cost more than the clip on a planner's
# small arrays (benchmarks/ab_speed.py); where NumPy keeps it elsewhere, np.clip itself
_clip: Any = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", np.clip)

STATE_CLIP_STDS = 100.0
"""Predicted states are clipped to the replay data's mean ± this many standard deviations per dimension.

A model compounding its own errors over a long rollout of a fast unstable system can grow without bound
until float32 overflows and the danger scores turn NaN; a state this far outside everything seen is an
extrapolation anyway. The bound is far, so that it only stops runaway rollouts: the narrow statistics of
the first episodes must not clip real predictions (benchmarks/README.md has how far is far enough)."""


def _folded_layers(
    network: StackedMLP, inputs: Normalizer, outputs: Normalizer | None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The network's (weight (members, in, out), bias (members, 1, out)) pairs as float32 arrays, with
    x -> (x - mean) / std folded into the first layer and y -> y * std + mean into the last."""
    with torch.no_grad():
        layers = [(w.detach().clone(), b.detach().clone()) for w, b in zip(network.weights, network.biases)]
        w, b = layers[0]
        layers[0] = (w / inputs.std[None, :, None], b - ((inputs.mean / inputs.std) @ w).unsqueeze(1))
        if outputs is not None:
            w, b = layers[-1]
            layers[-1] = (w * outputs.std, b * outputs.std + outputs.mean)
    return [(w.numpy().astype(np.float32), b.numpy().astype(np.float32)) for w, b in layers]


def _hidden_then_out(x: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Layers after the first: (members, batch, width) -> (members, batch, out)."""
    for w, b in layers[:-1]:
        x = np.maximum(np.matmul(x, w) + b, 0.0)
    w, b = layers[-1]
    return np.matmul(x, w) + b


def _block_diagonal(weights: np.ndarray) -> np.ndarray:
    """(members, in, out) -> (members * in, members * out) with the members on the diagonal."""
    members, fan_in, fan_out = weights.shape
    out = np.zeros((members * fan_in, members * fan_out), dtype=weights.dtype)
    for m in range(members):
        out[m * fan_in : (m + 1) * fan_in, m * fan_out : (m + 1) * fan_out] = weights[m]
    return out


class RewardSnapshot:
    """An inference-only copy of a :class:`RewardModel` (float32 NumPy), the normalizers folded in."""

    def __init__(self, reward: RewardModel) -> None:
        obs_dim = reward.state_normalizer.mean.shape[0]
        self.candidates = reward.candidates.numpy().astype(np.float32)  # (k, input_dim) model inputs
        action_dim = self.candidates.shape[1]
        inputs = Normalizer(2 * obs_dim + action_dim)  # [s, a, s']: the state's statistics twice, a as it is
        with torch.no_grad():
            for start in (0, obs_dim + action_dim):
                inputs.mean[start : start + obs_dim] = reward.state_normalizer.mean
                inputs.std[start : start + obs_dim] = reward.state_normalizer.std
        layers = [(w[0], b[0]) for w, b in _folded_layers(reward.network, inputs, reward.reward_normalizer)]
        first_w, self._first_b = layers[0]
        self._w_state = first_w[:obs_dim]
        self._w_action = first_w[obs_dim : obs_dim + action_dim]
        self._w_next = first_w[obs_dim + action_dim :]
        self._rest = layers[1:]

    def action_inputs(self, actions: np.ndarray) -> np.ndarray:
        """Candidate indices (...) int, or internal box actions (..., d) float -> model inputs (..., input_dim)."""
        return self.candidates[actions] if np.issubdtype(actions.dtype, np.integer) else actions.astype(np.float32)

    def rewards(self, states: np.ndarray, inputs: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """(n, obs_dim), (n, input_dim) model inputs, (n, obs_dim) -> (n,) predicted rewards."""
        x = states @ self._w_state + inputs @ self._w_action + next_states @ self._w_next + self._first_b
        for w, b in self._rest:
            x = np.maximum(x, 0.0) @ w + b
        return x[:, 0]


class _DangerSnapshot:
    """The danger map's part of a snapshot, and the bounds predicted states are clipped to; ``reward``
    is the reward model's snapshot for the reward-aware objective (None without one); ``set_value``
    adds the survival value, ``set_policy`` the amortized policy."""

    reward: RewardSnapshot | None = None
    _v_layers: list[tuple[np.ndarray, np.ndarray]] | None = None
    _v_members: list[list[tuple[np.ndarray, np.ndarray]]] = []
    """A value ensemble's members (each as ``_v_layers``); empty for one value network."""
    value_judge = "worst"
    """How a value ensemble's members make one V (:meth:`value_logits`): 'worst', 'mean' or 'best'."""
    _v_compiled: compiled.OneHidden | None = None
    n_candidates: int
    _t_compiled: compiled.OneHidden | None = None
    _t_shared_first = False
    """Whether every member of ``_t_compiled`` has the same first-layer weights (f(s, a) over candidates)."""
    """The transition model as the compiled loops take it: one member per candidate action."""
    _p_layers: list[tuple[np.ndarray, np.ndarray]] | None = None

    def __init__(self, danger: DangerModel, states: Normalizer, clip: bool) -> None:
        mean, std = states.mean.numpy().astype(np.float32), states.std.numpy().astype(np.float32)
        bound = STATE_CLIP_STDS * std if clip else np.full_like(std, np.inf)
        self._clipped = clip  # predicted states bounded: logits are numbers unless the weights are not
        self._low, self._high = mean - bound, mean + bound
        self._d_layers, self._d_compiled = _one_member(danger)

    def set_value(self, value: DangerModel | None) -> None:
        """Plan with this survival value (a network of the danger map's kind, or an ensemble of them), or
        with none. An ensemble's value is read in NumPy (the compiled rule takes one network)."""
        self._v_members = []
        if value is not None and value.members > 1:
            layers = _folded_layers(value.network, value.normalizer, None)
            self._v_members = [[(w[m], b[m]) for w, b in layers] for m in range(value.members)]
            self._v_layers, self._v_compiled = self._v_members[0], None
            return
        self._v_layers, self._v_compiled = (None, None) if value is None else _one_member(value)

    def with_judge(self, judge: str) -> Self:
        """This snapshot with a value ensemble's members judged by ``judge`` (``plan_ensemble``); itself
        where there is no value ensemble or the judge is already that."""
        if not self._v_members or judge == self.value_judge:
            return self
        judged = copy.copy(self)
        judged.value_judge = judge
        return judged

    def set_policy(self, policy: AmortizedPolicy | None) -> None:
        """Act with this amortized policy where it is confident, or with none."""
        self._p_layers = None if policy is None else _one_member(policy)[0]

    def _compiled_steps(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, compiled.OneHidden] | None:
        """What the compiled rollouts take for these actions (:func:`survive.models.compiled.rollout`): the
        member each row goes through at every step, the box inputs and their weights, the network; None
        where the transition model does not compile. Candidate indices pick the member, with no inputs."""
        if self._t_compiled is None:
            return None
        if np.issubdtype(actions.dtype, np.integer):
            # the loops do not check bounds: an index NumPy would refuse would read other memory
            if actions.size and not 0 <= actions.min() <= actions.max() < self.n_candidates:
                raise IndexError(
                    f"candidate indices must lie in [0, {self.n_candidates}), got {actions.min()}..{actions.max()}"
                )
            return np.ascontiguousarray(actions, dtype=np.int64), _NO_INPUTS, _NO_WEIGHTS, self._t_compiled
        return self._box_steps(actions)

    def _box_steps(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, compiled.OneHidden] | None:
        """:meth:`_compiled_steps` for box actions (batch, horizon, input_dim): None but for f(s, a)."""
        return None

    def compiled_rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray | None:
        """:meth:`rollout` in the compiled loop; None where it does not compile."""
        steps = self._compiled_steps(actions)
        if steps is None:
            return None
        members, inputs, w_input, network = steps
        return compiled.rollout(_float32(states), members, inputs, w_input, *network, self._low, self._high)

    def rollout_danger(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`rollout` and the danger logits of the states visited, in one compiled pass: -> the states
        (horizon, batch, obs_dim) and their logits (horizon, batch); None where a network has other than
        one hidden layer (then the caller reads the danger itself)."""
        steps = self._compiled_steps(actions)
        if steps is None or self._d_compiled is None:
            return None
        members, inputs, w_input, network = steps
        return compiled.rollout_danger(
            _float32(states), members, inputs, w_input, *network, *self._d_compiled, self._low, self._high
        )

    def rollout_least_peak(
        self, states: np.ndarray, actions: np.ndarray, order: np.ndarray, margin: float, real: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Each row's sequences rolled out until they are sure to lose to its best
        (:func:`survive.models.compiled.rollout_least_peak`): states (batch, obs_dim), actions (batch * n,
        horizon[, d]), row b's sequences b * n .. b * n + n - 1, tried in ``order`` (n,), ``real`` (batch
        * n,) the steps of each that are its own -> the largest danger logits (batch * n,), where they are
        exact (batch * n,) bool, and the rows whose filled sequences were shown to lose (batch,) bool;
        None where the networks do not compile or a survival value joins the score (it would need every
        end state), or the predicted states are not clipped (a runaway model's NaN could hide behind a
        stop, where full scoring would see it)."""
        steps = self._compiled_steps(actions)
        if steps is None or self._d_compiled is None or self._v_layers is not None or not self._clipped:
            return None
        members, inputs, w_input, network = steps
        return compiled.rollout_least_peak(
            _float32(states), members, inputs, w_input, *network, *self._d_compiled, self._low, self._high,
            len(order), np.ascontiguousarray(order, dtype=np.int64), margin, np.ascontiguousarray(real, np.int64),
        )  # fmt: skip

    def follow_rule_until_losing(
        self, states: np.ndarray, steps: int, first_logits: np.ndarray, k: int, margin: float
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The closed-loop continuations of plans' k first actions, each stopped once it is sure to lose
        to another (:func:`survive.models.compiled.follow_rule` with k > 0): states (batch * k, obs_dim)
        where the first actions lead, first_logits (batch * k,) their danger logits -> the candidates
        taken (steps, batch * k) int64 (filler after a stop) and the steps really taken (batch * k,)
        int64; None where a network does not compile or there is a survival value (the rule then ranks
        by it, and a plan's score needs its end state), and where predicted states are not clipped."""
        if k < 1 or len(states) % k or len(first_logits) != len(states):
            # the loops do not check bounds: rows that are not whole plans would read past the arrays
            raise ValueError(
                f"follow_rule_until_losing: {len(states)} states and {len(first_logits)} first logits are not "
                f"whole plans of k={k} first actions each"
            )
        if self._t_compiled is None or self._d_compiled is None or self._v_layers is not None or not self._clipped:
            return None
        taken, _, _, real = compiled.follow_rule(
            _float32(states), steps, *self._t_compiled, *self._d_compiled, *self._d_compiled, compiled.NO_VALUE,
            1.0, self._low, self._high, self._t_shared_first, _float32(first_logits), k, margin,
        )  # fmt: skip
        return taken, real

    def follow_rule(
        self, states: np.ndarray, steps: int, score: str, discount: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The one-step rule followed ``steps`` steps through the models in one compiled call: what
        :func:`survive.planning.rule.follow_rule` computes step by step, candidates ranked as
        :meth:`survive.planning.scores.LeastDanger.rank_next` ranks them (``score``, ``discount``: the
        objective's plan score and discount, which matter only with a survival value). (n, obs_dim) -> the
        candidates taken (steps, n) int64, the danger logits they led to (steps, n) float64, the last
        states (n, obs_dim) float32 (whatever the input's dtype); None where a network has other than one
        hidden layer (then the caller steps)."""
        value = self._v_compiled if self._v_layers is not None else self._d_compiled  # unread without a value
        if self._t_compiled is None or self._d_compiled is None or value is None:
            return None
        kind = compiled.NO_VALUE if self._v_layers is None else compiled.SCORE_KINDS[score]
        return compiled.follow_rule(
            _float32(states),
            steps,
            *self._t_compiled,
            *self._d_compiled,
            *value,
            kind,
            discount,
            self._low,
            self._high,
            self._t_shared_first,
            _NO_FIRST_LOGITS,
            0,
            0.0,
        )[:3]

    def danger_logits(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (batch,) pre-sigmoid danger."""
        return _logits(states, self._d_layers)

    def policy_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch, n_candidates) the amortized policy's logits; None without one."""
        return None if self._p_layers is None else _outputs(states, self._p_layers)

    def value_logits(self, states: np.ndarray) -> np.ndarray | None:
        """(batch, obs_dim) -> (batch,) the survival value's pre-sigmoid V(s); None without a value. A value
        ensemble's members judged by ``value_judge``: the largest logit ('worst'), the smallest ('best'),
        or their mean ('mean')."""
        if self._v_members:
            logits = np.stack([_logits(states, layers) for layers in self._v_members])
            if self.value_judge == "mean":
                return logits.mean(axis=0)
            return logits.max(axis=0) if self.value_judge == "worst" else logits.min(axis=0)
        return None if self._v_layers is None else _logits(states, self._v_layers)

    def danger(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (batch,) danger in [0, 1]."""
        return sigmoid(self.danger_logits(states))


def _one_member(
    model: DangerModel | AmortizedPolicy,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], compiled.OneHidden | None]:
    """A network over states, its normalizer folded in: [(weight (in, out), bias (1, out))], and the same
    for the compiled loops (None unless it has one hidden layer)."""
    layers = _folded_layers(model.network, model.normalizer, None)
    return [(w[0], b[0]) for w, b in layers], compiled.one_hidden(layers)


def _outputs(states: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """A network over (batch, obs_dim) states -> (batch, out)."""
    x = states
    for w, b in layers[:-1]:
        x = x @ w
        x += b  # in place: the same sums, one temporary fewer
        np.maximum(x, 0.0, out=x)
    w, b = layers[-1]
    out = x @ w
    out += b
    return out


def _logits(states: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """A one-output network on (batch, obs_dim) states -> (batch,) logits."""
    return _outputs(states, layers)[:, 0]


class PerActionSnapshot(_DangerSnapshot):
    """Inference-only copies of a PerActionTransitionModel and a DangerModel (float32 NumPy; rollouts and
    the one-step rule in compiled loops where the networks have one hidden layer: :mod:`~survive.models.compiled`)."""

    candidates = None
    """No action inputs: an action picks its own network."""

    def __init__(self, transition: PerActionTransitionModel, danger: DangerModel, clip: bool = True) -> None:
        super().__init__(danger, transition.state_normalizer, clip)
        self.n_candidates = transition.n_candidates  # one network per action
        layers = _folded_layers(transition.networks, transition.state_normalizer, transition.delta_normalizer)
        first_w, first_b = layers[0]
        # one matmul computes every action's first layer: (obs_dim, n_actions * width)
        self._t_first_w = np.concatenate(list(first_w), axis=1)
        self._t_first_b = np.concatenate(list(first_b), axis=1)
        self._t_width = first_w.shape[2]
        self._t_rest = layers[1:]
        # for rollouts, where each row takes one action: later hidden layers as block-diagonal 2-D
        # matrices and the last layer stacked, so a row's one-hot mask over the hidden units selects
        # its action's network inside plain matmuls (no gathers or batched matmuls per step)
        self._t_blocks = [(_block_diagonal(w), np.concatenate(list(b), axis=1)) for w, b in layers[1:-1]]
        last_w, last_b = layers[-1]
        self._t_last_w = np.concatenate(list(last_w), axis=0)  # (n_actions * width, obs_dim)
        self._t_last_b = last_b[:, 0]  # (n_actions, obs_dim)
        self._t_compiled = compiled.one_hidden(layers)

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (n_actions, batch, obs_dim): the next state under every action."""
        hidden = states @ self._t_first_w + self._t_first_b
        if not self._t_rest:  # a network without hidden layers
            deltas = hidden.reshape(len(states), self.n_candidates, -1).transpose(1, 0, 2)
        else:
            hidden = np.maximum(hidden, 0.0).reshape(len(states), self.n_candidates, self._t_width)
            deltas = _hidden_then_out(hidden.transpose(1, 0, 2), self._t_rest)
        return _clip(states[None] + deltas, self._low, self._high)

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Follow each row's action sequence through the models.

        states: (batch, obs_dim); actions: (batch, horizon) int -> (horizon, batch, obs_dim), the
        predicted states after each step.
        """
        if len(self._t_rest) == 0:
            raise ValueError("rollouts need transition models with at least one hidden layer")
        fast = self.compiled_rollout(states, actions)
        if fast is not None:
            return fast
        batch, horizon = actions.shape
        steps = actions.T  # (horizon, batch)
        one_hot = np.eye(self.n_candidates, dtype=np.float32)[steps][..., None]  # (horizon, batch, A, 1)
        last_bias = self._t_last_b[steps]  # (horizon, batch, obs_dim)
        visited = np.empty((horizon, batch, states.shape[1]), dtype=np.float32)
        x = states.astype(np.float32)
        # each hidden layer's units, for every action, written in place step after step; a row's one-hot
        # over the actions (broadcast over each action's units) keeps only its action's network
        first = np.empty((batch, self._t_first_w.shape[1]), dtype=np.float32)
        hidden_layers = [np.empty((batch, w.shape[1]), dtype=np.float32) for w, _ in self._t_blocks]
        step_to = np.empty((batch, states.shape[1]), dtype=np.float32)
        for step in range(horizon):
            np.matmul(x, self._t_first_w, out=first)
            first += self._t_first_b
            np.maximum(first, 0.0, out=first)
            first.reshape(batch, self.n_candidates, -1)[...] *= one_hot[step]
            hidden = first
            for (w, b), out in zip(self._t_blocks, hidden_layers):
                np.matmul(hidden, w, out=out)
                out += b
                np.maximum(out, 0.0, out=out)
                out.reshape(batch, self.n_candidates, -1)[...] *= one_hot[step]
                hidden = out
            np.matmul(hidden, self._t_last_w, out=step_to)
            np.add(x, step_to, out=step_to)
            step_to += last_bias[step]
            x = _clip(step_to, self._low, self._high, out=visited[step])
        return visited


def _float32(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float32)


_NO_INPUTS, _NO_WEIGHTS = np.zeros((1, 0), np.float32), np.zeros((0, 1), np.float32)
"""The compiled rollouts' box inputs and their weights where actions are candidates: none."""
_NO_FIRST_LOGITS = np.zeros(0, np.float32)
"""The compiled rule's first logits where it follows every row in full (k = 0): none."""


class ConditionedSnapshot(_DangerSnapshot):
    """Inference-only copies of a ConditionedTransitionModel f(s, a) and a DangerModel (float32 NumPy; with
    candidate actions, rollouts and the one-step rule in compiled loops where f has one hidden layer, each
    candidate's input folded into the hidden layer's bias)."""

    def __init__(self, transition: ConditionedTransitionModel, danger: DangerModel, clip: bool = True) -> None:
        super().__init__(danger, transition.state_normalizer, clip)
        self.n_candidates = transition.n_candidates
        self.candidates = transition.candidates.numpy().astype(np.float32)  # (k, input_dim) model inputs
        self._encode_int = not transition.actions.continuous  # int sequences index the candidates
        obs_dim = transition.state_normalizer.mean.shape[0]
        layers = _folded_layers(
            transition.network,
            _StateOnly(transition.state_normalizer, self.candidates.shape[1]),
            transition.delta_normalizer,
        )
        layers = [(w[0], b[0]) for w, b in layers]  # one member
        first_w, self._first_b = layers[0]
        self._w_state, self._w_action = first_w[:obs_dim], first_w[obs_dim:]
        self._rest = layers[1:]
        self._box_compiled: compiled.OneHidden | None = None
        if len(layers) == 2:  # for the compiled loops
            k, ((w2, b2),) = self.n_candidates, self._rest
            # with candidates, a network each, its action folded into the hidden bias
            first_b = self._first_b + self.candidates @ self._w_action  # (k, width)
            per_candidate = [(np.repeat(self._w_state[None], k, 0), first_b[:, None])]
            self._t_compiled = compiled.one_hidden(
                [*per_candidate, (np.repeat(w2[None], k, 0), np.repeat(b2[None], k, 0))]
            )
            # with box actions, the network of the state alone, each step's action added to its sums
            self._t_shared_first = True
            self._box_compiled = compiled.one_hidden([(self._w_state[None], self._first_b[None]), (w2[None], b2[None])])
            self._w_action_compiled = _float32(self._w_action)

    def _box_steps(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, compiled.OneHidden] | None:
        """Box actions in the compiled loops: member 0 without its candidate's input, each step's own added."""
        if self._box_compiled is None:
            return None
        batch, horizon = actions.shape[:2]
        if actions.ndim != 3 or actions.shape[2] != self._w_action.shape[0]:
            raise ValueError(f"box actions must be (batch, horizon, {self._w_action.shape[0]}), got {actions.shape}")
        inputs = _float32(actions.reshape(batch * horizon, -1))
        return np.zeros((batch, horizon), np.int64), inputs, self._w_action_compiled, self._box_compiled

    def _out(self, hidden: np.ndarray) -> np.ndarray:
        x = np.maximum(hidden, 0.0) if self._rest else hidden
        for i, (w, b) in enumerate(self._rest):
            x = x @ w + b
            if i < len(self._rest) - 1:
                x = np.maximum(x, 0.0)
        return x

    def next_states_all(self, states: np.ndarray) -> np.ndarray:
        """(batch, obs_dim) -> (n_candidates, batch, obs_dim): the next state under every candidate action."""
        from_state = states @ self._w_state + self._first_b  # (batch, width)
        from_action = self.candidates @ self._w_action  # (k, width)
        return _clip(states[None] + self._out(from_state[None] + from_action[:, None]), self._low, self._high)

    def rollout(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """states: (batch, obs_dim); actions: (batch, horizon) int (candidate indices) or (batch, horizon,
        input_dim) float (internal actions) -> (horizon, batch, obs_dim), the predicted states after each step."""
        fast = self.compiled_rollout(states, actions)
        if fast is not None:
            return fast
        inputs = self.candidates[actions] if np.issubdtype(actions.dtype, np.integer) else actions
        from_action = np.matmul(inputs.astype(np.float32), self._w_action).transpose(1, 0, 2)  # (horizon, batch, width)
        horizon, batch = from_action.shape[:2]
        visited = np.empty((horizon, batch, states.shape[1]), dtype=np.float32)
        x = states.astype(np.float32)
        for step in range(horizon):
            step_to = x + self._out(x @ self._w_state + self._first_b + from_action[step])
            x = _clip(step_to, self._low, self._high, out=visited[step])
        return visited


class _StateOnly(Normalizer):
    """The input normalizer of f(s, a): the state's statistics, identity on the action inputs."""

    def __init__(self, states: Normalizer, action_dim: int) -> None:
        super().__init__(len(states.mean) + action_dim)
        with torch.no_grad():
            self.mean[: len(states.mean)] = states.mean
            self.std[: len(states.std)] = states.std


Snapshot = PerActionSnapshot | ConditionedSnapshot | EnsembleSnapshot


def snapshot(
    transition: TransitionModel,
    danger: DangerModel,
    clip: bool = True,
    reward: RewardModel | None = None,
    value: DangerModel | None = None,
    policy: AmortizedPolicy | None = None,
    judge: str = "worst",
) -> Snapshot:
    """The NumPy snapshot of either kind of transition model, with the danger map (and the reward model
    the survival value and the amortized policy, when given). ``clip``: clip predicted states to the fitted state
    normalizer's mean ± STATE_CLIP_STDS std (only meaningful once it is fitted). An ensemble of transition
    models gives an :class:`~survive.models.ensemble.EnsembleSnapshot` of its members, judged by ``judge``."""
    if transition.ensemble > 1:
        members = [
            snapshot(transition.member(i), danger, clip, reward, value, policy, judge)
            for i in range(transition.ensemble)
        ]
        return EnsembleSnapshot(members, judge)
    models: PerActionSnapshot | ConditionedSnapshot
    if isinstance(transition, ConditionedTransitionModel):
        models = ConditionedSnapshot(transition, danger, clip)
    else:
        models = PerActionSnapshot(transition, danger, clip)
    models.reward = None if reward is None else RewardSnapshot(reward)
    models.set_value(value)
    models.set_policy(policy)
    return models.with_judge(judge)
