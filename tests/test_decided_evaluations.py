"""Evaluations that stop once their outcome is decided: the same verdicts as full evaluations, at less cost."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from survive.callbacks import EvalCallback
from survive.compare.recorder import CurveRecorder
from survive.evaluation import evaluate, evaluate_until_decided, make_eval_envs, step_reward_bound


class Slipping:
    """A CartPole controller that takes the wrong action where a hash of the observation says so (a
    deterministic policy whose returns spread from tens to 500: slip 0.2 averages about 466 over seeds 5-14)."""

    def __init__(self, slip: float) -> None:
        self.slip, self.calls = slip, 0

    def predict(self, obs, state=None, deterministic=True):
        self.calls += 1
        o = np.asarray(obs, np.float64)
        good = ((o[..., 2] + 0.3 * o[..., 3]) > 0).astype(np.int64)
        wrong = np.abs(np.sin(o.sum(-1) * 1e4)) < self.slip
        return np.where(wrong, 1 - good, good), state


def _played(how: str, n: int):
    return gym.make("CartPole-v1") if how == "one by one" else make_eval_envs("CartPole-v1", n)


@pytest.mark.parametrize("how", ["one by one", "batched"])
@pytest.mark.parametrize("slip", [0.1, 0.2, 0.3])
def test_every_verdict_is_the_full_evaluations(how: str, slip: float) -> None:
    full = evaluate(Slipping(slip), _played(how, 10), 10, seed=5)
    for threshold in (100.0, 300.0, 460.0, float(full.mean()), 470.0, 475.0, 500.0, 501.0):
        agent = Slipping(slip)
        decided = evaluate_until_decided(agent, _played(how, 10), 10, threshold, seed=5)
        assert decided.passed == (full.mean() >= threshold), (threshold, full.mean(), decided.best_mean)
        if decided.decided_early:
            assert full.mean() <= decided.best_mean < threshold  # a true upper bound, below the threshold
            assert np.isnan(decided.std)
        else:  # played in full: the same returns
            np.testing.assert_array_equal(decided.returns, full)
            assert decided.best_mean == pytest.approx(full.mean())


@pytest.mark.parametrize("how", ["one by one", "batched"])
def test_a_missed_threshold_stops_the_evaluation_early(how: str) -> None:
    full_agent, agent = Slipping(0.3), Slipping(0.3)
    evaluate(full_agent, _played(how, 10), 10, seed=5)
    decided = evaluate_until_decided(agent, _played(how, 10), 10, 475.0, seed=5)
    assert decided.decided_early
    assert not decided.passed
    assert agent.calls < full_agent.calls / 2  # the returns average 195: the miss is clear within the first episodes
    assert not decided.finished.all()


def test_the_state_dropped_is_decided_the_same_way() -> None:
    full = evaluate(Slipping(0.2), "CartPole-v1", 10, seed=5, pass_state=False)
    decided = evaluate_until_decided(Slipping(0.2), "CartPole-v1", 10, 475.0, seed=5, pass_state=False)
    assert decided.passed == (full.mean() >= 475.0)
    assert decided.decided_early


def test_an_env_whose_step_reward_is_not_known_needs_one() -> None:
    class Zero:
        def predict(self, obs, state=None, deterministic=True):
            return np.zeros((len(obs), 1), np.float32), state

    with pytest.raises(ValueError, match="pass step_reward"):
        evaluate_until_decided(Zero(), "Pendulum-v1", 2, -100.0, seed=0)
    # Pendulum's reward is at most 0 a step: with that bound a threshold above what zero pushes earn is
    # decided before the episodes end, and one below it plays them whole
    assert evaluate_until_decided(Zero(), "Pendulum-v1", 2, 0.0, seed=0, step_reward=0.0).decided_early
    assert not evaluate_until_decided(Zero(), "Pendulum-v1", 2, -1e9, seed=0, step_reward=0.0).decided_early


def test_known_step_reward_bounds() -> None:
    assert step_reward_bound(gym.spec("CartPole-v1")) == 1.0
    assert step_reward_bound(gym.spec("InvertedPendulum-v5")) == 1.0
    assert step_reward_bound(gym.spec("InvertedDoublePendulum-v5")) == 10.0
    assert step_reward_bound(gym.spec("Hopper-v5")) is None  # its forward reward has no bound


def test_eval_callback_stops_training_at_the_same_step() -> None:
    """The callback's verdicts with decide_early are those of full evaluations; only missing ones cost less."""

    def stopping_step(decide_early: bool) -> tuple[int, list[bool], list[tuple[int, float, float]]]:
        callback = EvalCallback(
            "CartPole-v1", eval_freq=10, n_eval_episodes=10, seed=5, stop_at_return=475.0, decide_early=decide_early
        )
        slip_schedule = iter([0.4, 0.3, 0.2, 0.1, 0.1])  # the policy improves at each evaluation

        class Learner:
            num_timesteps = 0

            def predict(self, obs, state=None, deterministic=True):
                return self.policy.predict(obs, state, deterministic)

        learner = Learner()
        callback.init_callback(learner)
        callback.on_training_start({"total_timesteps": 50})
        for step in range(1, 51):
            learner.num_timesteps = step
            if step % 10 == 0:
                learner.policy = Slipping(next(slip_schedule))
            if not callback.on_step({}):
                break
        return learner.num_timesteps, callback.decided_early, callback.evaluations

    full_step, full_flags, full_evals = stopping_step(False)
    early_step, early_flags, early_evals = stopping_step(True)
    assert full_step == early_step == 40  # slip 0.1 is the first to average 475 (496.7)
    assert full_flags == [False] * 4
    assert early_flags == [True, True, True, False]
    for (_, full_mean, _), (_, bound, _) in zip(full_evals, early_evals):
        assert bound >= full_mean - 1e-9
    assert early_evals[-1] == full_evals[-1]


def test_eval_callback_refuses_decide_early_without_a_threshold_or_a_bound() -> None:
    with pytest.raises(ValueError, match="stop_at_return"):
        EvalCallback("CartPole-v1", decide_early=True)
    with pytest.raises(ValueError, match="pass step_reward"):
        EvalCallback("Pendulum-v1", n_eval_episodes=2, stop_at_return=-100.0, decide_early=True)


def test_recorder_marks_the_points_it_decided_early() -> None:
    envs = make_eval_envs("CartPole-v1", 10)
    full = CurveRecorder(envs, [10, 20], 10, 5, stateless=True)
    early = CurveRecorder(envs, [10, 20], 10, 5, stateless=True, decide_at=475.0)
    for recorder in (full, early):
        recorder.record(Slipping(0.3), 10)
        recorder.record(Slipping(0.1), 20)
    missed, solved = early.points
    assert missed["eval_decided_early"]
    assert missed["eval_decided_early_stateless"]
    assert full.points[0]["eval_return_mean"] <= missed["eval_return_mean"] < 475.0
    assert not solved["eval_decided_early"]
    assert not solved["eval_decided_early_stateless"]
    assert solved["eval_return_mean"] == full.points[1]["eval_return_mean"] >= 475.0
    assert "eval_decided_early" not in full.points[0]


def test_where_every_step_costs_an_unfinished_episode_can_still_end_at_once():
    from survive.evaluation import _Tally

    tally = _Tally(2, threshold=-100.0, step_reward=-1.0, limit=200)
    tally.step(0, -50.0, True)  # one episode ended at -50 ...
    tally.step(1, -60.0, False)  # ... the other is at -60 and could end now
    assert tally.best_mean() == -55.0
    assert not tally.decided()


def test_a_wrapped_env_or_envs_of_other_limits_are_bounded_safely():
    from gymnasium.wrappers import TransformReward

    scaled = TransformReward(gym.make("CartPole-v1"), lambda r: 10.0 * r)  # 10 a step: CartPole's bound would be wrong
    with pytest.raises(ValueError, match="or it is wrapped"):
        evaluate_until_decided(Slipping(0.1), scaled, 2, 4750.0, seed=5)
    # the evaluation's bound is the longest limit of its envs, so a short one does not fail the others
    envs = [gym.make("CartPole-v1", max_episode_steps=10), gym.make("CartPole-v1")]
    full = evaluate(Slipping(0.1), envs, 2, seed=5)
    decided = evaluate_until_decided(Slipping(0.1), envs, 2, 250.0, seed=5)
    assert full.mean() >= 250.0
    assert decided.passed


def test_a_recorder_refuses_to_decide_above_the_return_it_stops_at():
    with pytest.raises(ValueError, match="decide_at=490 above stop_at_return=475"):
        CurveRecorder(make_eval_envs("CartPole-v1", 2), [10], 2, 5, stop_at_return=475.0, decide_at=490.0)


def test_replanning_needs_a_sequence_planner():
    from survive import SurviveConfig

    with pytest.raises(ValueError, match="plan_replan_above=0.5 is invalid: expected None with planner='greedy'"):
        SurviveConfig(planner="greedy", plan_replan_above=0.5)
