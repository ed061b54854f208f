"""SurviveShield: a danger shield learned from another agent's experience, and what it rests on
(Survive.observe_episode's checks, actions in the env's units read back, the look-ahead score)."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig
from survive.actions import action_set
from survive.planning import TIE_TOLERANCE, LeastDanger, greedy_continuations, lookahead_scores
from survive.shield import SHIELD_JSON, SurviveShield
from tests.helpers import BALANCE, TINY, sequence_scores


def test_observe_episode_takes_whole_episodes_of_the_spaces_actions():
    agent = Survive.from_spaces(gym.spaces.Box(-1, 1, (2,)), gym.spaces.Discrete(3, start=1), SurviveConfig(**TINY))
    with pytest.raises(ValueError, match=r"T \+ 1 observations and T actions, got 2 observations and 2 actions"):
        agent.observe_episode(np.zeros((2, 2)), np.array([1, 1]), 0.0, True, False)
    with pytest.raises(ValueError, match=r"T \+ 1 observations and T actions, got 3 observations and 1 actions"):
        agent.observe_episode(np.zeros((3, 2)), np.array([1]), 0.0, True, False)
    with pytest.raises(ValueError, match=r"integers in Discrete\(3, start=1\), got \[0\]"):
        agent.observe_episode(np.zeros((2, 2)), np.array([0]), 0.0, True, False)
    with pytest.raises(ValueError, match="T \\+ 1 observations and T actions, got 1 observations and 0 actions"):
        agent.observe_episode(np.zeros((1, 2)), np.zeros(0, np.int64), 0.0, True, False)
    with pytest.raises(ValueError, match="ends terminated or truncated; got neither"):
        agent.observe_episode(np.zeros((2, 2)), np.array([1]), 0.0, False, False)
    agent.observe_episode(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([3]), 0.0, True, False)
    assert agent.replay.view("actions").tolist() == [2]
    assert agent.failures == 1


def test_actions_in_the_envs_units_read_back_as_the_internal_ones():
    box = action_set(gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 10.0], np.float32)))
    internal = np.array([[-1.0, 1.0], [0.5, -0.5], [0.0, 0.0]], np.float32)
    np.testing.assert_allclose(box.from_env(box.to_env(internal)), internal, atol=1e-6)
    np.testing.assert_allclose(box.from_env(np.array([[5.0, -3.0]])), [[1.0, -1.0]])  # past a bound: the bound
    with pytest.raises(ValueError, match="finite"):
        box.from_env(np.array([[np.nan, 0.0]]))
    discrete = action_set(gym.spaces.Discrete(4, start=-1))
    assert discrete.from_env(np.array([[-1], [2]])).tolist() == [0, 3]  # SB3's (n_envs, 1) too
    with pytest.raises(ValueError, match="integers in"):
        discrete.from_env(np.array([0.5]))


@pytest.fixture(scope="module")
def look_ahead_models():
    """The models of two trained agents, without and with the survival value, trained once for the module."""
    agents = {
        value: Survive("CartPole-v1", config=SurviveConfig(**TINY, survival_value=value), seed=3)
        for value in (False, True)
    }
    return {value: agent.learn(300).models.snapshot() for value, agent in agents.items()}


@pytest.mark.parametrize("value", [False, True], ids=["no value", "value"])
@pytest.mark.parametrize("score, discount", [("max", 1.0), ("max", 0.8), ("mean", 0.9)])
def test_the_look_ahead_scores_a_candidates_arrival_as_the_planner_scores_its_closed_loop_rollout(
    look_ahead_models, states, score, discount, value
):
    models, horizon = look_ahead_models[value], 4
    arrivals = models.next_states_all(states)  # (n_actions, batch, obs_dim): where each candidate leads
    got = np.stack([lookahead_scores(models, a, horizon, LeastDanger(score, discount)) for a in arrivals], axis=1)
    expected = sequence_scores(
        models, states, greedy_continuations(models, states, horizon, LeastDanger(score, discount)), score, discount
    )
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    # one step ahead: the arrival's danger, and the survival value's discounted danger beyond it
    one_step = lookahead_scores(models, arrivals[0], 1, LeastDanger(score, discount))
    danger = 1 / (1 + np.exp(-models.danger_logits(arrivals[0]).astype(np.float64)))
    if not value:
        np.testing.assert_allclose(np.exp(one_step) if score == "max" else one_step, danger, rtol=1e-5)
        return
    beyond = 1 / (1 + np.exp(-models.value_logits(arrivals[0]).astype(np.float64)))
    if score == "max":
        np.testing.assert_allclose(np.exp(one_step), np.maximum(danger, discount * beyond), rtol=1e-5)
    else:
        np.testing.assert_allclose(one_step, (danger + discount * beyond) / 2, rtol=1e-5)


def _play(env, policy, steps, seed):
    """Steps of ``policy(obs)`` in ``env``; returns the terminations of each episode's end, in order."""
    obs, _ = env.reset(seed=seed)
    ends = []
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            ends.append(terminated)
            obs, _ = env.reset()
    return ends


def test_a_shield_learns_to_keep_a_random_agent_alive_on_cartpole():
    rng = np.random.default_rng(0)
    shield = SurviveShield(gym.make("CartPole-v1"), seed=0)
    shielded = _play(shield, lambda obs: int(rng.integers(2)), 3_000, seed=0)
    alone = _play(gym.make("CartPole-v1"), lambda obs: int(rng.integers(2)), 3_000, seed=0)
    assert shield.steps == 3_000
    assert shield.interventions > 0
    assert shield.failures == sum(shielded)
    # a random agent fails every ~22 steps; through the shield it fails several times less often
    assert sum(shielded) * 4 < sum(alone), (sum(shielded), sum(alone))


def test_a_shield_keeps_a_random_push_on_an_unstable_system_alive_and_says_what_it_did():
    rng = np.random.default_rng(1)
    shield = SurviveShield(gym.make(BALANCE), seed=1, config=SurviveConfig(gradient_steps_per_env_step=1.0))
    reports = []
    obs, _ = shield.reset(seed=1)
    for _ in range(3_000):
        action = rng.uniform(-2.0, 2.0, size=1).astype(np.float32)
        obs, reward, terminated, truncated, info = shield.step(action)
        reports.append((action, info["shield"]))
        assert reward == (0.0 if info["shield"]["replaced"] else 1.0)  # Balance pays 1 a step; the penalty is 1
        if terminated or truncated:
            obs, _ = shield.reset()
    replaced = [(a, r) for a, r in reports if r["replaced"]]
    assert replaced
    assert all(r["danger_sent"] < r["danger"] and r["danger"] > 0.5 for _, r in replaced)
    assert all(float(r["action"][0]) in (-2.0, 0.0, 2.0) for _, r in replaced)  # a candidate: no push or a full one
    assert all(np.array_equal(r["action"], a) for a, r in reports if not r["replaced"])  # passed through as is
    alone = _play(gym.make(BALANCE), lambda obs: rng.uniform(-2.0, 2.0, size=1).astype(np.float32), 3_000, seed=1)
    assert shield.failures * 3 < sum(alone), (shield.failures, sum(alone))


@pytest.mark.parametrize("env_id", ["CartPole-v1", BALANCE])
def test_a_check_looks_at_the_other_candidates_only_for_a_proposal_it_vetoes(env_id, monkeypatch):
    rng = np.random.default_rng(4)
    env = SurviveShield(gym.make(env_id), seed=4, config=SurviveConfig(gradient_steps_per_env_step=1.0))
    env.action_space.seed(4)
    _play(env, lambda obs: env.action_space.sample(), 1_500, seed=4)
    shield, agent = env.shield, env.shield.survive
    models, c = agent.models.snapshot(), agent.config
    assert agent.actions.n_candidates <= shield.alone_first_above  # few candidates: all at once, in one batch
    looked_at = []
    foreseen = type(shield)._foreseen
    monkeypatch.setattr(type(shield), "_foreseen", lambda self, s: looked_at.append(len(s)) or foreseen(self, s))
    shield.screen(agent.replay.view("states")[0], env.action_space.sample())
    assert looked_at == [agent.actions.n_candidates + agent.actions.continuous]
    shield.alone_first_above = 0  # as for a box of many candidates (Hopper's 27): the proposal alone first
    vetoed = 0
    visited = agent.replay.view("states")[rng.choice(len(agent.replay), size=100)]
    # a threshold that half the proposals pass, so that both paths are taken
    shield.threshold = float(np.median([shield.screen(o, env.action_space.sample())[1]["danger"] for o in visited]))
    for obs in visited:
        action = env.action_space.sample()
        looked_at.clear()
        sent, report = shield.screen(obs, action)
        # the decision a check of every candidate at once would make
        state = np.asarray(obs, np.float32)[None]
        internal = agent.actions.from_env(np.asarray(action)[None])
        arrivals = models.next_states_all(state)[:, 0]
        if agent.actions.continuous:
            arrivals = np.concatenate([models.rollout(state, internal[:, None])[0], arrivals])
        dangers = np.exp(lookahead_scores(models, arrivals, shield.horizon, LeastDanger(c.plan_score, c.plan_discount)))
        own = dangers[0] if agent.actions.continuous else dangers[int(internal[0])]
        options = dangers[1:] if agent.actions.continuous else dangers
        assert report["danger"] == pytest.approx(own, rel=1e-4, abs=1e-6)
        if abs(own - shield.threshold) > 1e-4 and abs(own - options.min() - TIE_TOLERANCE) > 1e-5:  # not float noise
            assert report["replaced"] == (own > shield.threshold and options.min() < own - TIE_TOLERANCE)
        # the proposal alone first; every candidate only past the threshold (a discrete proposal is then
        # judged again in their batch, so float noise can put it back under: counted by what was looked at)
        assert looked_at in ([1], [1, len(options)])
        if looked_at == [1]:
            assert report["danger"] <= shield.threshold
            assert not report["replaced"]
        elif report["danger"] > shield.threshold + 1e-6:
            assert looked_at == [1, len(options)]
        vetoed += len(looked_at) == 2
    assert 0 < vetoed < 100  # both paths were taken


def test_a_fresh_shield_knows_nothing_so_changes_nothing_before_the_first_failure():
    shield = SurviveShield(gym.make("CartPole-v1"), seed=0)
    obs, _ = shield.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = shield.step(0)  # always left: fails in about 10 steps
        assert info["shield"]["replaced"] is False
        assert info["shield"]["action"] == 0
    assert terminated
    assert shield.failures == 1
    assert shield.interventions == 0


def test_a_saved_shield_decides_as_the_one_that_saved_it(tmp_path):
    rng = np.random.default_rng(2)
    shield = SurviveShield(gym.make("CartPole-v1"), threshold=0.3, penalty=2.5, seed=2)
    _play(shield, lambda obs: int(rng.integers(2)), 1_500, seed=2)
    folder = shield.save(tmp_path / "shield")
    loaded = SurviveShield.load(folder, gym.make("CartPole-v1"))
    assert loaded.shield.threshold == 0.3
    assert loaded.shield.horizon == shield.shield.horizon
    assert loaded.shield.learning is False
    assert loaded.shield.penalty == 2.5
    assert (loaded.steps, loaded.interventions, loaded.failures) == (
        shield.steps,
        shield.interventions,
        shield.failures,
    )
    observations = rng.normal(scale=0.3, size=(50, 4)).astype(np.float32)
    decisions = [(shield.screen(o, a)[1], loaded.screen(o, a)[1]) for o in observations for a in (0, 1)]
    assert all(mine == theirs for mine, theirs in decisions)
    assert any(mine["replaced"] for mine, _ in decisions)  # the comparison covers replacements too
    before = loaded.shield.survive.num_timesteps
    _play(loaded, lambda obs: int(rng.integers(2)), 100, seed=3)
    assert loaded.shield.survive.num_timesteps == before
    assert loaded.steps == shield.steps + 100
    (folder / SHIELD_JSON).unlink()
    with pytest.raises(FileNotFoundError, match="not a folder SurviveShield.save wrote"):
        SurviveShield.load(folder, gym.make("CartPole-v1"))


def test_a_trained_agent_can_be_the_shield_and_intervene_counts_what_screen_replaces():
    from survive.shield import DangerShield

    agent = Survive("CartPole-v1", SurviveConfig(**TINY), seed=4).learn(400)
    shield = DangerShield.from_agent(agent, threshold=0.3, learning=False)
    assert shield.survive is agent
    assert shield.threshold == 0.3
    assert not shield.learning
    observations = np.random.default_rng(4).normal(scale=0.4, size=(60, 4)).astype(np.float32)
    reports = [shield.intervene(obs, action)[1] for obs in observations for action in (0, 1)]
    assert shield.interventions == sum(report["replaced"] for report in reports) > 0
    before = shield.interventions
    assert [shield.screen(obs, 0)[1] for obs in observations] == reports[::2]  # screen decides alike...
    assert shield.interventions == before  # ...and counts nothing
    with pytest.raises(ValueError, match="objective must be 'survival'"):
        DangerShield.from_agent(Survive("CartPole-v1", SurviveConfig(**TINY, objective="reward")))


def test_a_shield_refuses_settings_it_cannot_use():
    with pytest.raises(ValueError, match=r"threshold must be a danger in \[0, 1\], got 1.5"):
        SurviveShield(gym.make("CartPole-v1"), threshold=1.5)
    with pytest.raises(ValueError, match="penalty must be a finite reward >= 0"):
        SurviveShield(gym.make("CartPole-v1"), penalty=-1.0)
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        SurviveShield(gym.make("CartPole-v1"), horizon=0)
    with pytest.raises(ValueError, match="needs transition models with a hidden layer"):
        SurviveShield(gym.make("CartPole-v1"), config=SurviveConfig(planner="greedy", transition_hidden=()))
    with pytest.raises(RuntimeError, match="reset the env first"):
        SurviveShield(gym.make("CartPole-v1")).step(0)
    with pytest.raises(ValueError, match="objective must be 'survival', got 'reward'"):
        SurviveShield(gym.make("CartPole-v1"), config=SurviveConfig(objective="reward"))


@pytest.mark.learning
def test_one_shield_learns_from_every_copy_of_a_vectorized_env_as_sb3_steps_it():
    from stable_baselines3.common.env_util import make_vec_env

    from survive.vec_shield import VecSurviveShield

    short = {"max_episode_steps": 50}  # truncations too, which must not count as failures
    venv = VecSurviveShield(make_vec_env("CartPole-v1", n_envs=4, seed=0, env_kwargs=short), seed=0)
    rng = np.random.default_rng(0)
    obs, ends, last_observations = venv.reset(), [], []
    for _ in range(750):  # 3,000 steps in all
        obs, rewards, dones, infos = venv.step(rng.integers(2, size=4))
        replaced = np.array([info["shield"]["replaced"] for info in infos])
        assert np.array_equal(rewards, 1.0 - replaced)  # CartPole's 1 a step, less the penalty of 1 where vetoed
        for i in np.flatnonzero(dones):
            ends.append(not infos[i]["TimeLimit.truncated"])
            last_observations.append(infos[i]["terminal_observation"])
    survive = venv.shield.survive
    assert survive.episodes == len(ends)
    assert venv.failures == sum(ends)
    assert venv.shield.steps == 3_000
    assert venv.interventions > 0
    assert all("shield" in info for info in infos)
    assert 0 < sum(ends) < len(ends)
    # each episode ended at its terminal observation, not at the next episode's first (SB3 resets at once)
    next_states = survive.replay.view("next_states")
    assert len(next_states) == survive.num_timesteps
    assert np.array_equal(next_states[-1], last_observations[-1])  # the last episode to end, and where it ended
    alone = make_vec_env("CartPole-v1", n_envs=4, seed=0, env_kwargs=short)
    alone.reset()
    failures_alone = sum(int(alone.step(rng.integers(2, size=4))[2].sum()) for _ in range(750))
    assert sum(ends) * 3 < failures_alone, (sum(ends), failures_alone)


@pytest.mark.learning
def test_sb3s_ppo_trains_through_the_shield_and_a_shielded_policy_filters_its_predictions(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from survive.shield import DangerShield, ShieldedPolicy
    from survive.vec_shield import VecSurviveShield

    venv = VecSurviveShield(make_vec_env("CartPole-v1", n_envs=2, seed=1), seed=1)
    model = PPO("MlpPolicy", venv, n_steps=256, seed=1).learn(1_024)
    assert venv.shield.steps >= 1_024
    assert venv.failures == venv.shield.survive.failures > 0
    shield = DangerShield.load(venv.save(tmp_path / "shield"))
    policy = ShieldedPolicy(model, shield)
    observations = np.random.default_rng(1).normal(scale=0.5, size=(64, 4)).astype(np.float32)
    batch, _ = policy.predict(observations, deterministic=True)
    single = [policy.predict(o, deterministic=True)[0] for o in observations]
    assert batch.shape == (64,)
    assert np.array_equal(batch, np.array(single))
    raw, _ = model.predict(observations, deterministic=True)
    expected = [shield.screen(o, a)[0] for o, a in zip(observations, raw)]
    assert np.array_equal(batch, np.array(expected))
    assert policy.interventions == 2 * int((batch != raw).sum())
    assert policy.decisions == 2 * 64


def test_a_vectorized_shield_gives_each_copy_its_mask_and_a_masking_agent_proposes_nothing_it_would_veto():
    maskable = pytest.importorskip("sb3_contrib").MaskablePPO
    from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
    from stable_baselines3.common.env_util import make_vec_env

    from survive.vec_shield import VecSurviveShield

    settings = dict(seed=0, config=SurviveConfig(**TINY, gradient_steps_per_env_step=1.0))
    venv = VecSurviveShield(make_vec_env("CartPole-v1", n_envs=3, seed=0), threshold=0.3, **settings)
    with pytest.raises(RuntimeError, match="reset the env first"):
        venv.action_masks()
    assert is_masking_supported(venv)
    obs = venv.reset()
    shield = venv.shield
    rng = np.random.default_rng(0)
    for _ in range(200):  # the shield learns, so that the masks come to differ between copies and actions
        obs, *_ = venv.step(rng.integers(2, size=3))
    shield.threshold = float(np.median(shield.dangers(obs)))
    masks = get_action_masks(venv)
    assert masks.shape == (3, 2)
    assert masks.dtype == bool
    assert masks.tolist() == [shield.action_masks(o).tolist() for o in obs]  # the batch is each row alone
    assert np.allclose(shield.dangers(obs), [shield.dangers(o) for o in obs])
    assert masks.any(axis=1).all()  # where none passes, the least dangerous is let through
    assert [m.tolist() for m in venv.env_method("action_masks", indices=[2, 0])] == [
        masks[2].tolist(),
        masks[0].tolist(),
    ]
    assert venv.env_method("get_wrapper_attr", "spec")[0].id == "CartPole-v1"  # other calls still reach the copies
    shield.threshold = 0.3
    before = venv.interventions
    maskable("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0).learn(768)
    assert venv.interventions == before  # unmasked, the same agent's proposals are replaced (test_shield_wrappers)
    assert venv.shield.steps >= 600 + 768
    box = VecSurviveShield(make_vec_env(BALANCE, n_envs=2, seed=0), **settings)
    assert not box.has_attr("action_masks")


def test_the_shields_masks_keep_the_copies_own_masks_of_illegal_moves():
    pytest.importorskip("sb3_contrib")
    from sb3_contrib.common.maskable.utils import get_action_masks
    from sb3_contrib.common.wrappers import ActionMasker
    from stable_baselines3.common.env_util import make_vec_env

    from survive.vec_shield import VecSurviveShield

    forbidden = [1]  # the action each copy's own rules forbid (an illegal move), set below

    def masked(env):
        return ActionMasker(env, lambda _: np.arange(2) != forbidden[0])

    settings = dict(seed=0, config=SurviveConfig(**TINY, gradient_steps_per_env_step=1.0))
    venv = VecSurviveShield(make_vec_env("CartPole-v1", n_envs=2, seed=0, wrapper_class=masked), **settings)
    obs = venv.reset()
    assert get_action_masks(venv).tolist() == [[True, False]] * 2  # the shield allows both; the env only one
    rng = np.random.default_rng(0)
    for _ in range(200):  # the shield learns, so that its dangers come to differ between actions
        obs, *_ = venv.step(rng.integers(2, size=2))
    dangers = venv.shield.dangers(obs)
    safest = int(np.argmin(dangers[0]))
    assert dangers[0][safest] < dangers[0][1 - safest]
    forbidden[0] = safest  # the env forbids what the shield finds safest
    venv.shield.threshold = 0.0  # and the shield allows none: the least dangerous legal move, never the illegal
    masks = get_action_masks(venv)
    assert masks[0].tolist() == [i != safest for i in range(2)]
    assert [mask().tolist() for mask in venv.get_attr("action_masks")] == masks.tolist()
    assert venv.shield.action_masks(obs).tolist() == [[i == int(np.argmin(d)) for i in range(2)] for d in dangers]
    single = SurviveShield(masked(gym.make("CartPole-v1")), **settings)
    single.reset(seed=0)
    assert single.action_masks().tolist() == [i != safest for i in range(2)]
    venv.shield.dangers = lambda _: np.array([0.9, 0.2])  # the second action the safer
    nothing = venv.shield.action_masks(obs[0], np.array([False, False]))  # an env that allows nothing
    assert nothing.tolist() == [False, True]  # then every action is judged: the least dangerous of all
    del venv.shield.dangers
    with pytest.raises(ValueError, match="the env's action mask has shape"):
        venv.shield.action_masks(obs[0], np.array([True, True, True]))


def test_a_shielded_baseline_of_the_comparison_trains_and_is_evaluated_through_its_shield(monkeypatch):
    from survive.compare.algos import ALGOS
    from survive.compare.recorder import CurveRecorder, policy_fingerprint
    from survive.evaluation import make_eval_envs
    from survive.shield import DangerShield, ShieldedPolicy
    from survive.vec_shield import VecSurviveShield

    spec = ALGOS["ppo+shield"]
    hyperparams = spec.hyperparams("CartPole-v1")
    from survive.shield import DEFAULT_PENALTY, DEFAULT_THRESHOLD

    shield_settings = {"threshold": DEFAULT_THRESHOLD, "penalty": DEFAULT_PENALTY}
    assert hyperparams == {**ALGOS["ppo"].hyperparams("CartPole-v1"), "shield": shield_settings}
    agent, env = spec.build("CartPole-v1", 0, hyperparams)
    assert isinstance(env, VecSurviveShield)
    assert agent.get_env() is env
    assert env.num_envs == hyperparams["n_envs"]
    evaluated = []
    screen = DangerShield.screen
    monkeypatch.setattr(DangerShield, "screen", lambda self, obs, a: evaluated.append(1) or screen(self, obs, a))
    recorder = CurveRecorder(make_eval_envs("CartPole-v1", 2), [256], n_eval_episodes=2, eval_seed=0)
    spec.train(agent, env, recorder, 256, int(hyperparams["n_timesteps"]))
    assert recorder.done
    assert env.shield.steps >= 256
    playing = len(evaluated) - env.shield.steps  # the checks the evaluation made, beyond training's
    assert playing >= 2 * 8  # two episodes of CartPole last at least 8 steps each
    # the fingerprint that decides whether an evaluation is reused sees the shield's models too
    policy = ShieldedPolicy(agent, env.shield)
    before = policy_fingerprint(policy)
    with torch.no_grad():
        next(env.shield.survive.models.danger.parameters()).add_(1.0)
    assert policy_fingerprint(policy) != before
    assert before.startswith(policy_fingerprint(agent))


def test_the_readmes_shield_example_runs_as_written(capsys):
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    section = readme.split("## Survival as a safety layer for any agent")[1]
    code = section.split("```python\n")[1].split("```")[0]
    assert 'SurviveShield(gym.make("CartPole-v1")' in code
    assert code.count("20_000") == 2
    exec(compile(code.replace("20_000", "1_000"), "README.md", "exec"), {})  # shorter, the same code
    failures, interventions = map(int, capsys.readouterr().out.split())
    assert failures > 0
    assert interventions > 0


def test_a_loaded_shield_guards_every_copy_of_a_vectorized_env_with_box_actions_and_fits_only_its_spaces(tmp_path):
    from stable_baselines3.common.env_util import make_vec_env

    from survive.shield import DangerShield, ShieldedPolicy
    from survive.vec_shield import VecSurviveShield

    rng = np.random.default_rng(4)
    trained = SurviveShield(gym.make(BALANCE), seed=4)
    _play(trained, lambda obs: rng.uniform(-2, 2, size=1).astype(np.float32), 2_000, seed=4)
    folder = trained.save(tmp_path / "shield")
    venv = VecSurviveShield(make_vec_env(BALANCE, n_envs=3, seed=4), DangerShield.load(folder))
    obs = venv.reset()
    for _ in range(200):
        proposals = rng.uniform(-2, 2, size=(3, 1)).astype(np.float32)
        obs, rewards, _, infos = venv.step(proposals)
        assert rewards.dtype == np.float32
        assert all(info["shield"]["reward"] == 1.0 for info in infos)
        for proposal, info in zip(proposals, infos):
            sent = info["shield"]["action"]
            assert sent.shape == (1,)
            assert sent.dtype == np.float32
            assert info["shield"]["replaced"] or np.array_equal(sent, proposal)
    assert venv.steps == trained.steps + 600
    assert venv.interventions > trained.interventions
    policy = ShieldedPolicy(_Proposer(rng), DangerShield.load(folder))
    batch, _ = policy.predict(rng.normal(scale=0.5, size=(20, 1)).astype(np.float32))
    single, _ = policy.predict(np.array([0.9], np.float32))  # about to fall right: pushed back left
    assert batch.shape == (20, 1)
    assert batch.dtype == np.float32
    assert single.shape == (1,)
    assert single[0] < 0
    with pytest.raises(ValueError, match="the shield was built for Box"):
        VecSurviveShield(make_vec_env("CartPole-v1", n_envs=2), DangerShield.load(folder))


class _Proposer:
    """Always the same full push right, whatever the state: (n, 1) or (1,) actions."""

    def __init__(self, rng):
        self.rng = rng

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        batch = np.asarray(observation).ndim == 2
        actions = np.full((len(observation) if batch else 1, 1), 2.0, np.float32)
        return (actions if batch else actions[0]), state
