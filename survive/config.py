"""The Survive agent's hyperparameters: one frozen, validated dataclass.

Every field has a docstring under it; :func:`field_docs` reads them so the CLI's ``--help`` documents
itself from this file. Defaults were chosen on CartPole-v1 over 20 seeds (``benchmarks/README.md``) but
nothing in them is specific to CartPole: they are sizes, rates and horizons.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import inspect
import math
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Literal, get_args

Planner = Literal["greedy", "shooting", "cem", "tree"]
PLANNERS: tuple[str, ...] = get_args(Planner)
BoxSampling = Literal["grid", "uniform"]
BOX_SAMPLINGS: tuple[str, ...] = get_args(BoxSampling)
PlanScore = Literal["max", "mean", "survival"]
PLAN_SCORES: tuple[str, ...] = get_args(PlanScore)
Objective = Literal["survival", "reward"]
OBJECTIVES: tuple[str, ...] = get_args(Objective)
TransitionKind = Literal["auto", "per_action", "conditioned"]
TRANSITION_KINDS: tuple[str, ...] = get_args(TransitionKind)
ValueBackup = Literal["taken", "candidates"]
VALUE_BACKUPS: tuple[str, ...] = get_args(ValueBackup)
EnsembleJudge = Literal["worst", "mean", "best"]
ENSEMBLE_JUDGES: tuple[str, ...] = get_args(EnsembleJudge)
PRESETS: tuple[str, ...] = ("default", "paper")
"""Names accepted by :meth:`SurviveConfig.preset` (and the CLI's ``--preset``)."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _fail(name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"SurviveConfig.{name}={value!r} is invalid: expected {allowed}")


@dataclass(frozen=True)
class Accepts:
    """The values a field accepts, stated once: ``SurviveConfig`` checks them and the CLI's help shows them.

    kind: 'integer' (>= ``low``), 'number' (in the interval ``bounds`` from ``low`` to ``high``: '()',
    '(]', '[)' or '[]'), 'choice' (one of ``choices``), 'bool' or 'widths' (a tuple of positive
    integers); ``optional``: None too.
    """

    kind: str
    low: float = 0.0
    high: float = 1.0
    bounds: str = "[]"
    choices: tuple[str, ...] = ()
    optional: bool = False

    def holds(self, value: Any) -> bool:
        if value is None:
            return self.optional
        if self.kind == "integer":
            return _is_int(value) and value >= self.low
        if self.kind == "number":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                return False
            above = value > self.low if self.bounds[0] == "(" else value >= self.low
            return above and (value < self.high if self.bounds[1] == ")" else value <= self.high)
        if self.kind == "choice":
            return value in self.choices
        if self.kind == "bool":
            return isinstance(value, bool)
        return isinstance(value, tuple) and all(_is_int(w) and w >= 1 for w in value)  # widths

    def describe(self) -> str:
        """What is accepted, in words: "an integer >= 1", "a number in (0.0, 1.0]", ..."""
        text = {
            "integer": f"an integer >= {self.low:g}",
            "number": f"a number in {self.bounds[0]}{self.low}, {self.high}{self.bounds[1]}",
            "choice": f"one of {', '.join(map(repr, self.choices))}",
            "bool": "True or False",
            "widths": "a tuple of positive integers, e.g. (64, 64)",
        }[self.kind]
        return f"None or {text}" if self.optional else text


@dataclass(frozen=True)
class Tune:
    """Where ``survive tune`` searches a field (:mod:`survive.tune`), stated beside what it accepts.

    A number or integer field is searched in [``low``, ``high``] (on a log scale where ``log``; integers
    in steps of ``step``); a choice or bool field over every value it accepts. ``needs``: the name of a
    bool field that must be True for this one to matter (the value's settings need ``survival_value``),
    or ``"box"``: only for box action spaces. A test holds every range inside what the field accepts.
    """

    low: float = 0.0
    high: float = 1.0
    log: bool = False
    step: int = 1
    needs: str | None = None


def _integer(default: int, low: int, tune: Tune | None = None) -> Any:
    """A field of integers >= ``low``; ``tune``: its search range, where ``survive tune`` searches it."""
    return dataclasses.field(default=default, metadata={"accepts": Accepts("integer", low=low), "tune": tune})


def _real(
    default: float | None, bounds: str, high: float = 1.0, optional: bool = False, tune: Tune | None = None
) -> Any:
    """A field of finite numbers between 0 and ``high``, ends open or closed as ``bounds`` says; ``tune``:
    its search range, where ``survive tune`` searches it."""
    return dataclasses.field(
        default=default, metadata={"accepts": Accepts("number", 0.0, high, bounds, optional=optional), "tune": tune}
    )


def _tuned(default: Any, needs: str | None = None) -> Any:
    """A choice or bool field (what it accepts comes from its type) that ``survive tune`` searches."""
    return dataclasses.field(default=default, metadata={"tune": Tune(needs=needs)})


@dataclass(frozen=True)
class SurviveConfig:
    """Hyperparameters of :class:`survive.Survive` (paper section 4, Algorithm 1)."""

    reverse_horizon: int = _integer(10, low=1, tune=Tune(3, 30))
    """H_r: how many states before a termination share its danger (paper Eq. 7)."""

    gamma: float = _real(0.95, "()", tune=Tune(0.8, 0.99))
    """Discount of the reverse credit: the state k steps before a termination is labelled gamma**k."""

    reverse_horizon_share: float | None = _real(None, "(]", optional=True)
    """None: a failed episode's dangerous head reaches back reverse_horizon steps before the failure. A
    share s in (0, 1]: in an episode of T steps it reaches back at most ceil(s * T) steps (ceil(s * T) + 1
    states, the failure's own included), so that a short early episode, which failed because the agent
    still played at random, does not mark its start states as dangerous."""

    planner: Planner = _tuned("shooting")
    """How actions are chosen: 'greedy' scores each action's predicted next state (the paper's rule);
    'shooting' scores random action sequences through the models by their worst predicted danger
    and takes the first action of the safest; 'cem' refines the sequences' per-step action
    distributions over plan_iterations rounds (the cross-entropy method); 'tree' scores every sequence of
    plan_tree_depth candidate actions (an exhaustive search, for a few actions: n**depth sequences)."""

    plan_tree_depth: int = _integer(3, low=1)
    """Steps of every sequence the 'tree' planner scores (n_candidates**plan_tree_depth of them)."""

    plan_horizon: int = _integer(30, low=1, tune=Tune(3, 50, log=True))
    """Steps each sampled action sequence is rolled out through the transition models ('shooting', 'cem')."""

    plan_sequences: int = _integer(32, low=1, tune=Tune(8, 256, log=True))
    """Action sequences sampled per decision ('shooting'), or per round ('cem')."""

    plan_iterations: int = _integer(3, low=1)
    """Rounds of refinement per decision ('cem')."""

    plan_elites: int = _integer(8, low=1)
    """Safest sequences of a round that the next round's distributions move towards ('cem')."""

    plan_smoothing: float = _real(0.7, "(]")
    """Fraction of the way each round's distributions move towards the elites' frequencies ('cem')."""

    action_levels: int = _integer(3, low=3, tune=Tune(3, 21, step=2, needs="box"))
    """Box actions only: the push levels per dimension that candidate actions (and grid sampling) take,
    evenly spaced in [-1, 1], an odd number so that no push is one: 3 is {-1, 0, 1}; 21 steps by 0.1. A
    box of up to 3 dimensions has every combination as a candidate (levels**d), a larger one no push and
    each level along each axis alone (1 + d * (levels - 1)). A body that needs small pushes to stay up
    (the double pendulum: benchmarks/README.md, round 10) needs more levels."""

    plan_box_sampling: BoxSampling = "grid"
    """Box actions only: how random actions are drawn, for exploration and for the planner's first round of
    sequences. 'grid': each dimension full push either way or none ({-1, 0, 1} in the box's scaled
    units; CEM's later rounds refine continuously), the pushes that stop a falling body; 'uniform':
    anywhere in the box (benchmarks/README.md compares the two)."""

    plan_score: PlanScore = _tuned("max")
    """How a sequence is scored: 'max', its worst predicted danger; 'mean', its mean danger; 'survival', its
    predicted probability of failing, 1 - prod over t of (1 - D_t), with the survival value's D at its
    end where there is one: unlike 'max' it does not saturate when every sequence fails, so a failure
    in 9 steps still beats one in 5."""

    plan_discount: float = _real(1.0, "(]", tune=Tune(0.8, 1.0))
    """Weight discount**t of the danger predicted t steps ahead: below 1, a far, uncertain failure
    counts less than a near one, and of two failing sequences the later failure is preferred."""

    plan_persistence: float = _real(0.7, "[)")
    """Probability that a sampled action repeats the previous one in a sequence."""

    plan_greedy_rollouts: bool = _tuned(True)
    """Also score, for each first action, the sequence that follows the paper's one-step rule through
    the models afterwards ('shooting', 'cem'): a closed-loop candidate that can survive a long horizon
    where random open-loop sequences cannot, so a decision made from scratch sees which first action
    keeps the system alive."""

    plan_replan_above: float | None = _real(None, "(]", optional=True)
    """Event-triggered replanning ('shooting', 'cem'): where a decision brings its last plan (predict's
    state passed back, and in learn), keep that plan moved on by one step while the danger it foresees
    from the new state is at most this, and plan afresh only where it rises above it or an episode
    begins (a plan kept that long ends in its last action repeated, as a warm start's does). None (the
    default): plan at every step."""

    plan_warm_start: bool = True
    """Keep the last step's best plan, shifted by one step, among the candidates (when predict's state
    is passed back, and always in training)."""

    plan_ensemble: EnsembleJudge = "worst"
    """transition_ensemble or value_ensemble > 1: which member's prediction a plan follows at every step,
    and which member's V it reads (the largest, the mean or the smallest logit). 'worst': the one
    the danger map (and the survival value, the larger of the two logits) judges most dangerous, so a
    step the members disagree on reads as dangerous where any of them foresees danger (pessimism where
    the data is thin, as MOPO and Recovery RL's pessimistic critics are); 'mean': the members' mean
    prediction (PETS's and MBPO's expectation); 'best': the least dangerous one (optimism: where the
    members disagree, a way out one of them sees is tried)."""

    plan_ensemble_training: EnsembleJudge | None = dataclasses.field(
        default=None, metadata={"accepts": Accepts("choice", choices=ENSEMBLE_JUDGES, optional=True)}
    )
    """An ensemble (transition_ensemble or value_ensemble > 1): plan_ensemble's judge for the decisions
    learn makes; None: plan_ensemble's.
    'best' in training and 'worst' in predict explores the steps the members disagree on and deploys
    cautiously (optimism in the face of uncertainty while learning)."""

    plan_amortized_confidence: float = _real(0.9, "(]")
    """amortized: predict takes the policy network's action alone in the states where it gives that
    action more than this probability; the planner decides everywhere else (1.0: never alone)."""

    objective: Objective = "survival"
    """What the planner ('shooting' or 'cem') maximizes. 'survival': the paper's objective, the least
    dangerous predicted future. 'reward': the most predicted return over the plan (a reward model
    r(s, a, s') learns what the env pays) among the sequences whose predicted danger, scored as
    plan_score scores it, stays at or below danger_threshold; where none does, the least dangerous."""

    danger_threshold: float = _real(0.5, "(]")
    """objective='reward': the most danger a plan may be predicted to reach and still be chosen for
    its return (danger labels are gamma**(steps to the failure), so 0.5 rules out a failure foreseen
    within about 13 steps at gamma = 0.95)."""

    reward_discount: float = _real(0.99, "(]")
    """objective='reward': the predicted reward t steps ahead counts reward_discount**t in a plan's return."""

    reward_hidden: tuple[int, ...] = (64,)
    """objective='reward': hidden layer widths of the reward model (trained beside the transition
    models, with their batch size and gradient steps)."""

    reward_lr: float = _real(1e-3, "(]")
    """objective='reward': Adam learning rate of the reward model."""

    epsilon_start: float = _real(0.1, "[]", tune=Tune(0.0, 0.3))
    """Probability of a uniformly random action at the first training step."""

    epsilon_end: float = _real(0.0, "[]")
    """Probability of a random action once the schedule has decayed."""

    epsilon_decay_steps: int = _integer(1_000, low=0)
    """Training steps over which epsilon falls linearly from epsilon_start to epsilon_end."""

    epsilon_failing: float = _real(0.0, "[]")
    """Exploration that returns while training keeps failing: epsilon is at least epsilon_failing times
    the fraction of the last epsilon_failing_episodes episodes that failed (0: the schedule alone). An
    agent that has learned no way out of where it keeps falling tries random actions there again."""

    epsilon_failing_episodes: int = _integer(10, low=1)
    """epsilon_failing: how many of the latest ended episodes (or failure events) its fraction counts."""

    transition_model: TransitionKind = "auto"
    """'per_action': the paper's one network per discrete action; 'conditioned': one network f(s, a)
    with the action as an input (one-hot for discrete actions), whose cost does not grow with the
    number of actions; 'auto': per_action for Discrete action spaces, conditioned for Box ones."""

    transition_hidden: tuple[int, ...] = (64,)
    """Hidden layer widths of the transition model (of each action's, with 'per_action')."""

    transition_ensemble: int = _integer(1, low=1)
    """Members of an ensemble of transition models (PETS and MBPO use 5-7): independently initialized
    copies stacked in one batched layer, each trained on minibatches of its own (transition_batch_size
    each, so training costs this many times more). Where the data covers a state they agree; where it
    does not they disagree, and plans read that as plan_ensemble says. 1: one model, as the paper's."""

    danger_hidden: tuple[int, ...] = (64,)
    """Hidden layer widths of the danger model."""

    transition_lr: float = _real(1e-3, "(]", tune=Tune(1e-4, 1e-2, log=True))
    """Adam learning rate of the transition models."""

    danger_lr: float = _real(1e-3, "(]", tune=Tune(1e-4, 1e-2, log=True))
    """Adam learning rate of the danger model."""

    transition_batch_size: int = _integer(128, low=1)
    """Transitions per gradient step of the transition models."""

    danger_batch_size: int = _integer(128, low=2)
    """Labelled states per gradient step of the danger model, half dangerous and half safe."""

    transition_gradient_steps: int = _integer(200, low=0, tune=Tune(25, 400, log=True))
    """Gradient steps of the transition models after each episode."""

    danger_gradient_steps: int = _integer(200, low=0, tune=Tune(25, 400, log=True))
    """Gradient steps of the danger model after each episode that has taught it something."""

    gradient_steps_per_env_step: float | None = _real(None, "()", high=math.inf, optional=True)
    """None: each model takes its full gradient steps after every episode. A number r: after an
    episode of n steps each takes ceil(r * n) gradient steps, at most transition_gradient_steps and
    danger_gradient_steps, so that many short early episodes do not dominate the wall-clock."""

    buffer_size: int = _integer(100_000, low=1)
    """Capacity of the replay buffer of <s, a, s'> transitions (oldest overwritten first)."""

    danger_memory_size: int = _integer(20_000, low=1)
    """Capacity of each of the dangerous (head) and safe (tail) state memories."""

    keep_danger_memory: bool = True
    """Keep labelled states across episodes; False keeps only the last failed episode's (the paper's μ)."""

    danger_bootstrap: bool = _tuned(True)
    """Raise each state's danger target to gamma times the least danger of its predicted next states."""

    normalize: bool = True
    """Normalize model inputs and transition targets by the replay buffer's statistics."""

    compiled_training: bool = True
    """Take the transition models' and the danger map's gradient steps in compiled loops
    (:mod:`survive.models.compiled_fit`; networks of one hidden layer under a plain Adam, others keep
    PyTorch): the same minibatches and PyTorch's Adam on its own state, summed in another order, 2-5x
    fewer training seconds. Runs drift from PyTorch's in float32 rounding; on 80 paired fresh seeds of
    CartPole-v1 and InvertedPendulum-v5 they solved 62 against 63 with predict's state passed back, 56
    against 61 without (sign tests p = 1.0 and 0.3), the losses on the same memories equal to 1e-6
    (benchmarks/README.md, rounds 14-15). False trains them with PyTorch, as every other network is."""

    danger_prior: float = _real(0.02, "()")
    """Danger the untrained model predicts everywhere: the paper's optimistic start (all states safe)."""

    survival_value: bool = _tuned(False)
    """Also learn a survival value V(s) in [0, 1]: the discounted probability of failing anywhere in the
    state's future (gamma**(steps to the failure), as the danger labels are, without their
    reverse_horizon cut), by temporal differences on every stored transition, against a copy of itself
    refreshed at each training. Each plan's last predicted state is scored by it beside the danger map
    (and the shield's look-ahead too), so a plan sees the failures that lie beyond its horizon. Off by
    default (what it costs and gains on each env: benchmarks/README.md)."""

    value_hidden: tuple[int, ...] = (64,)
    """survival_value: hidden layer widths of the value network."""

    value_lr: float = _real(1e-3, "(]")
    """survival_value: Adam learning rate of the value network."""

    value_gamma: float | None = _real(None, "()", optional=True)
    """survival_value: the discount of the value's temporal difference; None: gamma, the labels'. V of a
    state n steps before a failure is value_gamma**n, so with 0.95 a failure 100 steps ahead reads as
    0.006, hard to tell from none; a body that falls far from the decision that caused it (Hopper) may
    need a value that sees farther (0.99: 0.37) than the danger labels do."""

    value_ensemble: int = _integer(1, low=1)
    """survival_value: independently initialized value networks, trained on the same minibatches against
    targets of their own (Bootstrapped DQN's heads). Where the data has been they agree; where it has
    not they disagree, and plans read their V as plan_ensemble says ('worst': the largest, 'best': the
    smallest, 'mean': the mean logit). 1: one network."""

    value_gradient_steps: int = _integer(50, low=0, tune=Tune(10, 200, log=True, needs="survival_value"))
    """survival_value: gradient steps of the value network after each episode (gradient_steps_per_env_step
    limits them as it limits the others); fewer than the other models' (benchmarks/README.md says why)."""

    value_backup: ValueBackup = _tuned("taken", needs="survival_value")
    """survival_value: what the value's temporal difference backs up. 'taken': the action the agent took,
    V(s) -> gamma * (1 after a failure, else V(s')): the value of the agent's own behaviour, exploration
    included. 'candidates': the best candidate action through the models, V(s) -> gamma * min over a of
    D(s'_a) + (1 - D(s'_a)) * V(s'_a), s'_a = f(s, a) and D the danger map: the value of acting by the
    planner's own one-step rule (value iteration, the form of survive.diagnostics' fitted value), which
    no exploratory step raises, at n_candidates model steps per state. D's labels are already discounted
    closeness to a failure, not a one-step chance of one, so near danger this target is pessimistic (it
    counts a failure both in D and in V): an upper bound, which is what a planner steering away needs."""

    value_failure_share: float = _real(0.25, "[)", tune=Tune(0.0, 0.5, needs="survival_value"))
    """survival_value: the share of each minibatch (danger_batch_size) drawn from the transitions that
    ended in a failure, so that rare failures are not forgotten among the many safe steps (Recovery RL's
    balanced batches; Lipton et al.'s "Sisyphean curse")."""

    amortized: bool = False
    """Also train a small policy network on the planner's own decisions (an amortized planner, as
    POPLIN's and TD-MPC's policy prior), and let it act alone in predict where it is confident
    (plan_amortized_confidence): one network pass instead of a plan. learn always plans (the planner is
    the teacher, and the policy trains on its choices, from a random stream of its own, so training is
    the same with it or without it). Discrete actions only."""

    amortized_hidden: tuple[int, ...] = (64,)
    """amortized: hidden layer widths of the policy network."""

    amortized_lr: float = _real(1e-3, "(]")
    """amortized: Adam learning rate of the policy network."""

    amortized_gradient_steps: int = _integer(50, low=0)
    """amortized: gradient steps of the policy network after each episode (gradient_steps_per_env_step
    limits them as it limits the others)."""

    amortized_memory_size: int = _integer(5_000, low=1)
    """amortized: the planner's most recent decisions (state, action) the policy learns from; older
    ones were made with older models."""

    failure: str = "terminated"
    """What counts as a failure, judged on the step that ends an episode: a name from
    survive.failure.FAILURES ('terminated': every termination; 'terminated_with_penalty': a
    termination whose last reward is negative, e.g. LunarLander's crash; 'never') or 'info:<key>',
    a failure when the last step's info[key] is true. Saved with the agent as this string."""

    failure_event: str | None = None
    """A failure inside an episode that goes on (a game's life lost, a point conceded), judged after every
    step that does not end the episode: 'life_lost' (info['lives'] fell: ALE), 'negative_reward' (the step's
    reward is negative) or 'info:<key>' (info[key] is true); survive.failure.FAILURE_EVENTS. Where it
    holds, the states since the last cut are labelled, remembered and trained on as a failed episode's,
    and play goes on. None (the default): failures only end episodes (failure). Saved as this string."""

    def __post_init__(self) -> None:
        hints = _hints()
        for f in dataclasses.fields(self):  # each field's own range: its metadata, or what its type allows
            value = getattr(self, f.name)
            accepts = f.metadata.get("accepts") or _accepts_of_type(hints[f.name])
            if accepts is not None and not accepts.holds(value):
                _fail(f.name, value, accepts.describe())
        # what one field asks of another
        if self.objective == "reward" and self.planner == "greedy":
            _fail("planner", self.planner, "'shooting' or 'cem' with objective='reward' (it plans a return)")
        if self.planner != "greedy" and not self.transition_hidden:
            _fail(
                "transition_hidden",
                (),
                f"at least one hidden layer with planner={self.planner!r} (its fast rollouts need one)",
            )
        if self.plan_replan_above is not None and self.planner not in ("shooting", "cem"):
            _fail(
                "plan_replan_above",
                self.plan_replan_above,
                f"None with planner={self.planner!r} (it keeps a sequence plan)",
            )
        if self.action_levels % 2 == 0:
            _fail("action_levels", self.action_levels, "an odd integer >= 3 (so that no push is a level)")
        if self.danger_memory_size < self.reverse_horizon + 1:  # a failure's whole head must fit
            _fail("danger_memory_size", self.danger_memory_size, f"an integer >= {self.reverse_horizon + 1}")
        from survive.failure import check_failure, check_failure_event

        for name, check in (("failure", check_failure), ("failure_event", check_failure_event)):
            value = getattr(self, name)
            if value is not None or name == "failure":
                try:
                    check(value)
                except ValueError as error:
                    _fail(name, value, str(error))

    def epsilon_at(self, step: int, recent_failed: Sequence[bool] = ()) -> float:
        """The exploration probability after ``step`` training steps: epsilon_start falling linearly to
        epsilon_end over epsilon_decay_steps, and at least epsilon_failing times the fraction of
        ``recent_failed`` (the latest ends, True where one failed) that failed."""
        progress = min(1.0, step / self.epsilon_decay_steps) if self.epsilon_decay_steps else 1.0
        scheduled = self.epsilon_start + progress * (self.epsilon_end - self.epsilon_start)
        if not self.epsilon_failing or not recent_failed:
            return scheduled
        return max(scheduled, self.epsilon_failing * sum(recent_failed) / len(recent_failed))

    @classmethod
    def paper(cls, **overrides: Any) -> SurviveConfig:
        """The literal reading of the paper: one-step greedy action choice, Eq. 7's labels only (no
        backup), danger trained on the last failed episode only, no input normalization, H_r = 10 and
        gamma = 0.9 (the paper gives no values for either). Network sizes and rates the paper does not
        give keep their defaults. Kept so that the default can be compared with it."""
        literal: dict[str, Any] = dict(
            planner="greedy",
            plan_greedy_rollouts=False,
            keep_danger_memory=False,
            normalize=False,
            danger_bootstrap=False,
            gamma=0.9,
            reverse_horizon=10,
            survival_value=False,  # the paper's agent sees danger only through its labels
        )
        literal.update(overrides)
        return cls(**literal)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SurviveConfig:
        """A named starting point: ``"default"`` (the measured defaults) or ``"paper"`` (:meth:`paper`)."""
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}: expected one of {', '.join(map(repr, PRESETS))}")
        return cls.paper(**overrides) if name == "paper" else cls(**overrides)

    def replace(self, **changes: Any) -> SurviveConfig:
        """A copy with some fields changed (validated like a new config); an unknown field raises a
        ValueError that names it and the closest known ones."""
        known = [f.name for f in dataclasses.fields(self)]
        for name in changes:
            if name not in known:
                close = difflib.get_close_matches(name, known, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise ValueError(f"SurviveConfig has no field {name!r}{hint}; its fields: {', '.join(known)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (tuples become lists)."""
        return {f.name: _jsonable(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def for_env(cls, env_id: str, hyperparams: str | Path | None = None, **overrides: Any) -> SurviveConfig:
        """The zoo's config for ``env_id`` (:mod:`survive.zoo`; ``hyperparams``: another zoo file), then
        ``overrides``; the default where the zoo has no entry. An entry's unknown field or bad value is a
        ValueError naming the file and the entry."""
        from survive.zoo import ZOO_FILE, zoo_entry

        entry = zoo_entry(env_id, hyperparams)
        try:
            return cls.from_dict({**entry, **overrides})
        except ValueError as error:
            texts = [key for key, value in entry.items() if isinstance(value, str) and _reads_as_number(value)]
            hint = f" (YAML read {', '.join(texts)} as text: write 1.0e-3, not 1e-3)" if texts else ""
            raise ValueError(f"{hyperparams or ZOO_FILE}, entry {env_id!r}: {error}{hint}") from None

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SurviveConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise a ValueError that lists the known ones."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"unknown SurviveConfig field(s) {unknown}; known fields: {sorted(known)}")
        values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**values)


def _reads_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _jsonable(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def _accepts_of_type(hint: Any) -> Accepts | None:
    """What a field accepts by its type alone: a Literal's values, a bool, widths (tuple[int, ...])."""
    if typing.get_origin(hint) is Literal:
        return Accepts("choice", choices=get_args(hint))
    if hint is bool:
        return Accepts("bool")
    if typing.get_origin(hint) is tuple:
        return Accepts("widths")
    return None  # str and str | None: checked by what they name (failure, failure_event)


@cache
def _hints() -> dict[str, Any]:
    return typing.get_type_hints(SurviveConfig)


def accepts(name: str) -> Accepts | None:
    """What the field ``name`` accepts (:class:`Accepts`; None for a name checked by what it names)."""
    f = next(f for f in dataclasses.fields(SurviveConfig) if f.name == name)
    return f.metadata.get("accepts") or _accepts_of_type(_hints()[name])


def tuned_fields() -> dict[str, tuple[Accepts, Tune]]:
    """The fields ``survive tune`` searches, in declaration order: name -> (what it accepts, where it is
    searched). The search space is declared here, beside each field's check, and nowhere else."""
    found = {}
    for f in dataclasses.fields(SurviveConfig):
        tune = f.metadata.get("tune")
        if tune is not None:
            found[f.name] = (accepts(f.name), tune)
    return found  # type: ignore[return-value]  # every tuned field has an Accepts (a number, choice or bool)


@cache
def field_docs(cls: type = SurviveConfig) -> dict[str, str]:
    """The docstring written under each dataclass field, by field name (read from the source)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for node, after in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                docs[node.target.id] = " ".join(str(after.value.value).split())
    return docs


PLANNING_FIELDS = frozenset(
    {
        "planner",
        "plan_tree_depth",
        "plan_horizon",
        "plan_sequences",
        "plan_iterations",
        "plan_elites",
        "plan_smoothing",
        "plan_box_sampling",
        "plan_score",
        "plan_discount",
        "plan_persistence",
        "plan_greedy_rollouts",
        "plan_warm_start",
        "plan_replan_above",
        "plan_amortized_confidence",
        "plan_ensemble",
        "plan_ensemble_training",
        "danger_threshold",
        "reward_discount",
    }
)
"""The fields that say how decisions are made, not what is learned: :meth:`survive.Survive.set_planning`
may change them, and the models never read them."""
