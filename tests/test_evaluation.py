"""evaluate: the greedy evaluation protocol, with predict's state passed back or dropped."""

import gymnasium as gym
import numpy as np
import pytest

from survive.evaluation import evaluate, evaluate_episodes, make_eval_envs
from tests.helpers import CORRIDOR, StateReader


def test_pass_state_gives_predict_its_state_back_from_each_episodes_start():
    agent = StateReader()
    returns = evaluate(agent, gym.make(CORRIDOR), 3, seed=0)
    # the first step of every episode has no state yet (None), the four others get the returned one
    np.testing.assert_array_equal(returns, [4.0, 4.0, 4.0])
    assert agent.states_given == 3 * 4


def test_without_pass_state_predict_never_gets_a_state():
    agent = StateReader()
    returns = evaluate(agent, gym.make(CORRIDOR), 3, seed=0, pass_state=False)
    np.testing.assert_array_equal(returns, [0.0, 0.0, 0.0])
    assert agent.states_given == 0


def test_evaluate_needs_an_episode():
    with pytest.raises(ValueError, match="n_episodes must be >= 1"):
        evaluate(StateReader(), gym.make(CORRIDOR), 0)


@pytest.mark.parametrize("pass_state", [True, False])
def test_a_batched_evaluation_scores_what_one_episode_at_a_time_scores(trained_agent, pass_state):
    # episode i starts from reset(seed + i) either way, and Survive decides a batch as one-by-one calls
    one_by_one = evaluate(trained_agent, gym.make("CartPole-v1"), 6, seed=3, pass_state=pass_state)
    batched = evaluate(trained_agent, make_eval_envs("CartPole-v1", 6), 6, seed=3, pass_state=pass_state)
    np.testing.assert_array_equal(batched, one_by_one)
    assert len(set(one_by_one.tolist())) > 1  # the episodes differ: their start states are not one replayed


def test_episode_i_starts_from_reset_with_seed_plus_i():
    starts = []

    class Recorder:
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            starts.append(np.array(observation, copy=True))
            raise StopIteration  # one observation per episode is all this test needs

    env = gym.make("CartPole-v1")
    for i in range(3):
        with pytest.raises(StopIteration):
            evaluate(Recorder(), env, 3, seed=7 + i)  # the first episode of each call
    expected = [gym.make("CartPole-v1").reset(seed=7 + i)[0] for i in range(3)]
    np.testing.assert_array_equal(np.array(starts), expected)
    starts.clear()
    with pytest.raises(StopIteration):
        evaluate(Recorder(), make_eval_envs("CartPole-v1", 3), 3, seed=7)
    np.testing.assert_array_equal(starts[0], expected)  # the batch's rows are episodes 0, 1, 2


def test_batched_evaluation_passes_the_state_back_only_to_running_episodes():
    agent = StateReader()
    returns = evaluate(agent, make_eval_envs(CORRIDOR, 3), 3, seed=0)
    np.testing.assert_array_equal(returns, [4.0, 4.0, 4.0])
    assert agent.states_given == 3 * 4
    np.testing.assert_array_equal(evaluate(agent, make_eval_envs(CORRIDOR, 3), 3, pass_state=False), [0, 0, 0])


def test_a_batched_evaluation_needs_one_env_per_episode():
    with pytest.raises(ValueError, match="one episode per env: got 2 envs for 3"):
        evaluate(StateReader(), make_eval_envs(CORRIDOR, 2), 3)
    from survive import EvalCallback

    with pytest.raises(ValueError, match="2 envs for 3 episodes"):  # when the callback is made, not mid-training
        EvalCallback(make_eval_envs(CORRIDOR, 2), n_eval_episodes=3)


def counted_updates(monkeypatch):
    """Replace evaluation's progress bar by one that notes each update's count; returns the list of counts."""
    from survive import evaluation

    updates = []

    class Bar:
        def __init__(self, progress, total):
            self.total = total

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def update(self, n=1):
            updates.append(n)

    monkeypatch.setattr(evaluation, "_bar", Bar)
    return updates


@pytest.mark.parametrize("batched", [False, True])
def test_the_progress_bar_counts_every_finished_episode_once(monkeypatch, batched):
    updates = counted_updates(monkeypatch)
    envs = make_eval_envs("CartPole-v1", 6) if batched else gym.make("CartPole-v1")
    returns = evaluate(StateReader(), envs, 6, seed=0, progress=True)
    assert len(set(returns.tolist())) > 1  # the episodes end at different steps, some while others go on
    assert sum(updates) == 6
    assert all(n >= 1 for n in updates)


def test_one_episode_is_enough_and_the_evaluation_seeds_sit_10000_past_training():
    from survive.evaluation import EVAL_SEED_OFFSET

    assert evaluate(StateReader(), gym.make(CORRIDOR), 1, seed=0).shape == (1,)
    assert evaluate(StateReader(), make_eval_envs(CORRIDOR, 1), 1, seed=0).shape == (1,)
    assert EVAL_SEED_OFFSET == 10_000  # what the README and every committed result say


def test_a_batched_evaluation_refuses_more_envs_than_episodes_too():
    with pytest.raises(ValueError, match="one episode per env: got 3 envs for 2"):
        evaluate(StateReader(), make_eval_envs(CORRIDOR, 3), 2)


@pytest.mark.parametrize("batched", [False, True])
def test_no_progress_bar_unless_asked_and_none_left_behind_when_asked(capsys, batched):
    envs = lambda: make_eval_envs(CORRIDOR, 3) if batched else gym.make(CORRIDOR)  # noqa: E731
    evaluate(StateReader(), envs(), 3, seed=0)
    assert capsys.readouterr().err == ""  # the default is quiet
    evaluate(StateReader(), envs(), 3, seed=0, progress=True)
    err = capsys.readouterr().err
    assert "Evaluating" in err
    assert "\n" not in err
    assert err.endswith("\r")


def test_an_unknown_env_id_for_evaluation_envs_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot make env 'NoSuchEnv-v9'"):
        make_eval_envs("NoSuchEnv-v9", 2)


def test_a_batched_evaluation_of_hundreds_of_episodes_compares_its_counts_by_value(monkeypatch):
    # 300 is past the small ints CPython keeps one object of: counts compared by identity would go wrong
    updates = counted_updates(monkeypatch)
    returns = evaluate(StateReader(), make_eval_envs(CORRIDOR, 300), 300, seed=0, progress=True)
    assert returns.shape == (300,)
    assert (returns == 4.0).all()
    assert updates == [300]  # all end at the fifth step; nothing is counted before


def test_an_env_id_is_evaluated_batched_on_envs_made_and_closed_for_it(trained_agent, monkeypatch):
    import survive.evaluation

    made = []

    class Closing(gym.Wrapper):
        closed = False

        def close(self):
            self.closed = True
            super().close()

    def make(env_id, n):
        made.extend(Closing(env) for env in make_eval_envs(env_id, n))
        return made[-n:]

    monkeypatch.setattr(survive.evaluation, "make_eval_envs", make)
    by_id = evaluate(trained_agent, "CartPole-v1", 4, seed=3)
    np.testing.assert_array_equal(by_id, evaluate(trained_agent, make_eval_envs("CartPole-v1", 4), 4, seed=3))
    assert len(made) == 4
    assert all(env.closed for env in made)


class _Crashes(gym.Wrapper):
    """CartPole whose even-seeded episodes flag a crash in info at their end, whatever ends them."""

    def reset(self, *, seed=None, options=None):
        self.crash = seed is not None and seed % 2 == 0
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "crashed": self.crash and (terminated or truncated)}


@pytest.mark.parametrize("batched", [False, True])
def test_evaluated_episodes_count_failures_by_the_predicate_and_never_a_time_limits_cut(batched):
    def env(limit):
        return _Crashes(gym.make("CartPole-v1", max_episode_steps=limit))

    class Left:  # pushes left at every step: CartPole falls in about ten steps
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return np.zeros(np.shape(observation)[:-1], np.int64), None

    envs = [env(200) for _ in range(4)] if batched else env(200)
    played = evaluate_episodes(Left(), envs, 4, seed=10)
    np.testing.assert_array_equal(played.failed, [True] * 4)  # 'terminated', an agent without a config's
    assert (played.lengths < 20).all()
    np.testing.assert_array_equal(played.returns, played.lengths)
    envs = [env(200) for _ in range(4)] if batched else env(200)
    crashed = evaluate_episodes(Left(), envs, 4, seed=10, failure="info:crashed")
    np.testing.assert_array_equal(crashed.failed, [True, False, True, False])  # seeds 10, 11, 12, 13
    envs = [env(5) for _ in range(4)] if batched else env(5)
    cut = evaluate_episodes(Left(), envs, 4, seed=10)
    np.testing.assert_array_equal(cut.lengths, [5] * 4)
    assert not cut.failed.any()  # cut by the time limit at 5 steps: survived


def test_survive_eval_prints_how_many_episodes_failed(trained_agent, tmp_path, capsys):
    from survive.cli import main

    folder = trained_agent.save(tmp_path / "agent")
    assert main(["eval", str(folder), "--episodes", "3"]) == 0
    printed = capsys.readouterr().out
    played = evaluate_episodes(trained_agent, make_eval_envs("CartPole-v1", 3), 3, seed=trained_agent.seed + 10_000)
    assert f"failed {int(played.failed.sum())} of 3 (failure='terminated')" in printed
    assert f"return {played.returns.mean():.1f}" in printed
