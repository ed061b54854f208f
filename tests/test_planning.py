import numpy as np

from survive.planning import least_dangerous_actions, pick_least, sample_sequences


class LineWorld:
    """A stand-in for the models: action 0 moves left, 1 right; danger grows to the right of 0."""

    n_actions = 2

    def next_states_all(self, states):
        return np.stack([states - 1.0, states + 1.0])

    def rollout(self, states, actions):
        steps = np.where(actions == 1, 1.0, -1.0).cumsum(axis=1).T[..., None]
        return states[None] + steps.astype(np.float32)

    def danger_logits(self, states):
        return np.maximum(states[:, 0], 0.0)


def test_pick_least_breaks_ties_at_random():
    rng = np.random.default_rng(0)
    picks = [pick_least(np.array([[0.3, 0.1, 0.1, 0.5]]), rng)[0] for _ in range(200)]
    assert set(picks) == {1, 2}
    assert pick_least(np.array([[2.0, 1.0], [0.0, 1.0]]), rng).tolist() == [1, 0]


def test_both_planners_move_away_from_danger():
    states = np.array([[2.0], [5.0]], dtype=np.float32)
    rng = np.random.default_rng(1)
    for planner in ("greedy", "shooting"):
        actions, _ = least_dangerous_actions(LineWorld(), states, planner, 3, 16, rng)
        assert actions.tolist() == [0, 0], planner


def test_shooting_tries_every_first_action_even_with_one_sequence():
    states = np.array([[3.0]], dtype=np.float32)
    # with two sequences, both first actions are forced in; the safe one must win
    actions = {
        int(least_dangerous_actions(LineWorld(), states, "shooting", 1, 2, np.random.default_rng(s))[0][0])
        for s in range(10)
    }
    assert actions == {0}


def test_warm_start_keeps_a_good_plan():
    # one sequence besides the forced first actions: the shifted previous plan must be among them
    states = np.array([[0.5]], dtype=np.float32)
    previous = np.zeros((1, 4), dtype=np.int64)  # all-left: the safest plan
    _, plans = least_dangerous_actions(LineWorld(), states, "shooting", 4, 3, np.random.default_rng(0), 0.0, previous)
    assert plans[0, :3].tolist() == [0, 0, 0]


def test_persistent_sequences_repeat_actions():
    rng = np.random.default_rng(0)
    plain = sample_sequences(rng, 1, 500, 20, 2, 0.0)
    sticky = sample_sequences(rng, 1, 500, 20, 2, 0.9)
    switches = lambda s: (np.diff(s, axis=2) != 0).mean()  # noqa: E731
    assert switches(sticky) < 0.1 < 0.4 < switches(plain)
    assert sticky[0, :2, 0].tolist() == [0, 1]
