import importlib.util
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from survive import Survive, SurviveConfig, evaluate
from survive.plots import (
    danger_grid,
    danger_pairs,
    danger_surfaces,
    grid_bounds,
    plot_training_curves,
    read_progress,
    record_video,
    save_figure,
    slice_state,
    state_info,
    termination_bounds,
    visited_states,
)
from survive.plots.grid import danger_in_batches
from survive.plots.video import compose_frame, danger_caption
from tests.helpers import TINY

pytest.importorskip("matplotlib")


class Drift(gym.Env):
    """An env the plots know nothing about: 3 unbounded dimensions, no names, no renderer."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = self.np_random.normal(scale=0.1, size=3).astype(np.float32)
        return self.state, {}

    def step(self, action):
        self.state = self.state + np.float32(0.1 if action else -0.1) + self.np_random.normal(scale=0.05, size=3)
        self.state = self.state.astype(np.float32)
        return self.state, 1.0, bool(abs(self.state[0]) > 1), False, {}


@pytest.fixture(scope="module")
def agent(tmp_path_factory):
    torch.set_num_threads(1)
    log_dir = tmp_path_factory.mktemp("run")
    trained = Survive("CartPole-v1", config=SurviveConfig(**TINY), seed=3, log_dir=log_dir).learn(250)
    return trained


@pytest.fixture(scope="module")
def drift_agent():
    torch.set_num_threads(1)
    return Survive(Drift(), config=SurviveConfig(**TINY), seed=0).learn(150)


def assert_non_blank_png(path):
    import matplotlib.image

    pixels = matplotlib.image.imread(path)
    assert pixels.ndim == 3
    assert pixels.shape[0] > 100
    assert pixels.shape[1] > 100
    assert pixels.std() > 0.01, f"{path} is blank"


def test_danger_pairs_values_are_agent_danger_at_the_grid_points(agent, tmp_path):
    fig, grids = danger_pairs(agent, resolution=20)
    assert [g.dims for g in grids] == [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    for grid in grids:
        assert grid.values.shape == (20, 20)
        np.testing.assert_array_equal(grid.values, agent.danger(grid.states).reshape(20, 20))
        others = [d for d in range(4) if d not in grid.dims]
        assert np.all(grid.states[:, others] == 0)  # the default slice
        assert grid.states[0, grid.dims[0]] == grid.xs[0]
        assert grid.states[-1, grid.dims[1]] == grid.ys[-1]
    # the panel draws the same numbers: the (0, 1) grid at row 3, column 5 is D at (xs[5], ys[3])
    x, y = grids[0].xs[5], grids[0].ys[3]
    assert grids[0].values[3, 5] == pytest.approx(float(agent.danger(np.array([[x, y, 0, 0]], np.float32))[0]))
    (path,) = save_figure(fig, tmp_path, "danger_pairs")
    assert_non_blank_png(path)


def test_danger_pairs_labels_units_and_the_envs_own_termination_boundaries(agent):
    info = state_info("CartPole-v1", 4)
    bounds = termination_bounds(info, agent.env)
    assert bounds == pytest.approx({0: 2.4, 2: 12 * math.pi / 180})  # Gymnasium's 12 degrees, not the paper's 15
    fig, _ = danger_pairs(agent, resolution=10)
    position_angle = fig.axes[1]
    assert position_angle.get_xlabel() == "cart position (m)"
    assert position_angle.get_ylabel() == "pole angle (deg)"
    vertical = sorted(
        line.get_xdata()[0] for line in position_angle.get_lines() if line.get_xdata()[0] == line.get_xdata()[1]
    )
    horizontal = sorted(
        line.get_ydata()[0] for line in position_angle.get_lines() if line.get_ydata()[0] == line.get_ydata()[1]
    )
    assert vertical == pytest.approx([-2.4, 2.4])
    assert horizontal == pytest.approx([-12, 12])
    assert any("danger D" in ax.get_ylabel() for ax in fig.axes)  # the shared colour bar


def test_grid_bounds_use_the_observation_space_where_finite_else_the_visited_range(agent):
    bounds = grid_bounds(agent)
    assert bounds[0] == pytest.approx([-4.8, 4.8])
    assert bounds[2] == pytest.approx([-0.41887903, 0.41887903])
    states, labels = visited_states(agent)
    assert len(states) == len(labels) > 0
    for dim in (1, 3):  # CartPole's velocities are unbounded
        assert np.isfinite(bounds[dim]).all()
        assert bounds[dim][0] < states[:, dim].min()
        assert bounds[dim][1] > states[:, dim].max()


def test_slices(agent):
    np.testing.assert_array_equal(slice_state(agent, None), np.zeros(4))
    np.testing.assert_allclose(slice_state(agent, "mean"), visited_states(agent)[0].mean(axis=0), rtol=1e-6)
    _, grids = danger_pairs(agent, resolution=8, slice=[0.1, 0.2, 0.03, 0.4], dims=[0, 2])
    assert len(grids) == 1
    assert grids[0].base.tolist() == pytest.approx([0.1, 0.2, 0.03, 0.4])
    assert np.all(grids[0].states[:, 1] == np.float32(0.2))


def test_danger_surfaces_one_panel_per_value_of_each_other_dimension(agent, tmp_path):
    fig, grids = danger_surfaces(agent, resolution=12)
    assert len(grids) == 10
    assert all(g.dims == (0, 2) for g in grids)
    assert [(float(g.base[1]), float(g.base[3])) for g in grids] == [(v, 0.0) for v in range(5)] + [
        (0.0, v) for v in range(5)
    ]
    for grid in grids:
        np.testing.assert_array_equal(grid.values, agent.danger(grid.states).reshape(12, 12))
    assert fig.axes[3].get_title() == "cart velocity = 3 m/s"
    assert fig.axes[7].get_title() == "pole angular velocity = 2 rad/s"
    (path,) = save_figure(fig, tmp_path, "danger_surfaces")
    assert_non_blank_png(path)

    fig, chosen = danger_surfaces(agent, axes=(1, 3), values=[-0.5, 0.5], vary=[2], resolution=6)
    assert [(g.dims, float(g.base[2])) for g in chosen] == [((1, 3), -0.5), ((1, 3), 0.5)]
    # --values are radians; the title says what the degree axes would show too
    assert fig.axes[1].get_title() == "pole angle = 0.5 (obs. units) = 28.6 deg"


def test_visited_overlay(agent, tmp_path):
    fig, _ = danger_pairs(agent, resolution=10, visited=True)
    scatter = fig.axes[0].collections[-1]
    assert len(scatter.get_offsets()) == len(visited_states(agent)[0])
    assert scatter.get_array().tolist() == pytest.approx(visited_states(agent)[1].tolist())
    paths = save_figure(fig, tmp_path, "visited", ["png", "svg", "pdf"])
    assert all(p.stat().st_size > 1000 for p in paths)
    fig, _ = danger_surfaces(agent, values=[0], resolution=6, visited=True)
    save_figure(fig, tmp_path, "visited_surfaces")


def test_an_env_without_names_or_bounds_still_gets_a_map(drift_agent, tmp_path):
    assert drift_agent.env_id is None
    bounds = grid_bounds(drift_agent)
    assert np.isfinite(bounds).all()
    assert np.all(bounds[:, 0] < bounds[:, 1])
    fig, grids = danger_pairs(drift_agent, resolution=10)
    assert len(grids) == 3
    assert fig.axes[0].get_xlabel() == "s0"
    assert fig.axes[0].get_ylabel() == "s1"
    for grid in grids:
        np.testing.assert_array_equal(grid.values, drift_agent.danger(grid.states).reshape(10, 10))
    assert_non_blank_png(save_figure(fig, tmp_path, "pairs")[0])
    fig, grids = danger_surfaces(drift_agent, values=[0, 1], resolution=8)
    assert len(grids) == 2
    assert grids[1].dims == (0, 1)
    assert grids[1].base[2] == 1
    assert_non_blank_png(save_figure(fig, tmp_path, "surfaces")[0])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"axes": (0, 4)}, "dimension 4 is out of range; this env has dimensions 0..3"),
        ({"axes": (2, 2)}, "names dimension 2 twice"),
        ({"axes": (0, 1, 2)}, "exactly 2 state dimensions, got 3"),
        ({"values": []}, "1 to 12 numbers"),
        ({"values": [float("nan")]}, "finite"),
        ({"values": ["fast"]}, "must be numbers"),
        ({"vary": [0]}, "must not contain the surface axes"),
        ({"vary": [1, 1]}, "names dimension 1 twice"),
        ({"resolution": 1}, "resolution must be an integer from 2"),
        ({"slice": [1.0, 2.0]}, "one per state dimension"),
        ({"slice": "median"}, "slice must be 'zero', 'mean'"),
    ],
)
def test_bad_surface_arguments_say_what_is_accepted(agent, kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        danger_surfaces(agent, **kwargs)


def test_bad_pair_arguments(agent, tmp_path):
    with pytest.raises(ValueError, match="at least 2 state dimensions"):
        danger_pairs(agent, dims=[1])
    with pytest.raises(ValueError, match=r"bounds must be \(4, 2\)"):
        danger_pairs(agent, bounds=np.zeros((4, 2)))
    fig, _ = danger_pairs(agent, resolution=4, dims=[0, 1])
    with pytest.raises(ValueError, match="png, svg or pdf"):
        save_figure(fig, tmp_path, "x", ["jpg"])


def test_danger_grid_is_batched_without_changing_values(agent):
    whole = danger_grid(agent, (0, 2), np.zeros(4), grid_bounds(agent), 30)
    batched = danger_in_batches(agent, whole.states, batch_size=7)
    # batches change only the float rounding of the matrix products
    np.testing.assert_allclose(batched.reshape(30, 30), whole.values, rtol=0, atol=1e-6)


def test_the_moving_average_is_centred_and_its_default_follows_the_run_length():
    from survive.plots.curves import auto_window, moving_average

    steps = np.array([0.0, 0, 0, 10, 10, 10])
    np.testing.assert_allclose(moving_average(steps, 3), [0, 0, 10 / 3, 20 / 3, 10, 10])  # no lag at the jump
    np.testing.assert_allclose(moving_average(np.array([1.0, np.nan, 3.0]), 3), [1, 2, 3])
    assert (auto_window(12), auto_window(100), auto_window(1000), auto_window(3)) == (2, 20, 20, 1)


def test_training_curves(agent, tmp_path):
    log = read_progress(agent.logger.log_dir)
    assert len(log["timesteps"]) == agent.episodes
    assert log["failures"][-1] == agent.failures
    fig = plot_training_curves([agent.logger.log_dir, agent.logger.log_dir / "progress.csv"], window=3)
    assert [ax.get_title() for ax in fig.axes][:2] == [
        "episode length (steps)",
        "failures (episodes the failure rule counts, cumulative)",
    ]
    assert_non_blank_png(save_figure(fig, tmp_path, "curves")[0])
    with pytest.raises(FileNotFoundError, match="no training log"):
        read_progress(tmp_path / "nowhere")


def test_compose_frame_shows_every_action():
    frame = compose_frame(np.full((100, 150, 3), 200, np.uint8), "hello", ["left", "right"], np.array([0.2, 0.9]), 1)
    assert frame.shape[0] % 16 == 0
    assert frame.shape[1] % 16 == 0
    assert frame.dtype == np.uint8
    orange = np.all(frame == (255, 127, 14), axis=-1)
    gray = np.all(frame == (158, 158, 158), axis=-1)
    assert orange.sum() > 4 * gray.sum() > 0  # the taken action's bar (D=0.9) in orange, the other's (0.2) in gray


def test_record_video_gif_and_mp4(agent, tmp_path):
    pytest.importorskip("pygame")
    from PIL import Image

    env = gym.make("CartPole-v1", render_mode="rgb_array", max_episode_steps=15)
    returns = record_video(agent, tmp_path / "episodes.gif", episodes=2, seed=0, env=env)
    assert returns.shape == (2,)
    assert np.all(returns >= 1)
    assert np.all(returns <= 15)
    with Image.open(tmp_path / "episodes.gif") as gif:
        assert gif.n_frames > 3
        gif.seek(2)
        assert np.asarray(gif.convert("RGB")).std() > 10
    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        record_video(agent, tmp_path / "episodes.mp4", episodes=1, seed=0, env=env, fps=10)
        assert (tmp_path / "episodes.mp4").stat().st_size > 1000


def test_record_video_errors(agent, drift_agent, tmp_path):
    with pytest.raises(ValueError, match="cannot render rgb_array frames"):
        record_video(drift_agent, tmp_path / "x.gif", env=Drift())
    with pytest.raises(ValueError, match="no id to make a rendering copy"):
        record_video(drift_agent, tmp_path / "x.gif")
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        record_video(agent, tmp_path / "x.avi")


def test_record_video_passes_the_state_back_or_drops_it(agent, tmp_path):
    pytest.importorskip("pygame")

    class Spy:
        """The agent, noting whether predict was handed a state."""

        def __init__(self, inner):
            self.inner, self.states_given = inner, 0

        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            self.states_given += state is not None
            return self.inner.predict(observation, state, episode_start, deterministic)

        def __getattr__(self, name):
            return getattr(self.inner, name)

    env = gym.make("CartPole-v1", render_mode="rgb_array", max_episode_steps=15)
    for pass_state in (True, False):
        spy = Spy(agent)
        returns = record_video(spy, tmp_path / "e.gif", episodes=2, seed=0, env=env, pass_state=pass_state)
        assert (spy.states_given > 0) == pass_state
        expected = evaluate(agent, gym.make("CartPole-v1", max_episode_steps=15), 2, seed=0, pass_state=pass_state)
        np.testing.assert_array_equal(returns, expected)


def test_danger_maps_of_a_multi_dimensional_observation_use_its_flattened_dimensions(tiny_config):
    from tests.helpers import GridWorld

    agent = Survive(GridWorld(), config=tiny_config.replace(reverse_horizon=1), seed=0).learn(40)
    bounds = grid_bounds(agent)
    assert bounds.shape == (6, 2)
    assert (bounds[:, 0] == 0).all()
    assert (bounds[:, 1] == 1).all()
    _, grids = danger_pairs(agent, resolution=5)
    assert len(grids) == 15  # one panel per pair of the 6 flattened dimensions
    np.testing.assert_array_equal(grids[0].values, agent.danger(grids[0].states).reshape(5, 5))


def test_the_video_bars_are_what_the_planner_foresees_and_the_orange_one_is_the_action_taken(
    agent, tmp_path, monkeypatch
):
    pytest.importorskip("pygame")
    from survive.plots import video

    foreseen, shown = [], []
    planned = type(agent).planned_dangers

    def spy_planned(self, states):
        foreseen.append((np.array(states[0]), planned(self, states)[0]))
        return planned(self, states)

    def spy_frame(screen, header, names, dangers, taken, scale, details, caption):
        shown.append((np.array(dangers), taken, caption))
        return np.zeros((16, 16, 3), np.uint8)

    monkeypatch.setattr(type(agent), "planned_dangers", spy_planned)
    monkeypatch.setattr(video, "compose_frame", spy_frame)
    env = gym.make("CartPole-v1", render_mode="rgb_array", max_episode_steps=6)
    record_video(agent, tmp_path / "e.gif", episodes=1, seed=0, env=env, fps=2, pass_state=False)
    steps = shown[: len(foreseen)]  # then the held last frame, with no action taken
    assert len(foreseen) == 6
    assert shown[6:]
    assert all(taken is None for _, taken, _ in shown[6:])
    for (state, dangers), (bars, taken, caption) in zip(foreseen, steps):
        np.testing.assert_array_equal(bars, dangers)
        action, _ = agent.predict(state, deterministic=True)  # as the video asked it, the state dropped
        assert taken == int(action)
        assert caption == f"worst danger D foreseen, {agent.planner.plan_length} steps"
    one_step = [agent.danger(agent.predict_next_states(state[None])[:, 0]) for state, _ in foreseen]
    assert any(not np.allclose(bars, d) for (bars, _, _), d in zip(steps, one_step))  # not the one-step danger


def test_the_video_says_which_danger_its_bars_show():
    assert danger_caption(SurviveConfig(), 30) == "worst danger D foreseen, 30 steps"
    assert (
        danger_caption(SurviveConfig(plan_score="mean", plan_discount=0.9), 5)
        == "mean danger D foreseen (discounted), 5 steps"
    )
    assert danger_caption(SurviveConfig(plan_score="survival"), 30) == "chance of failing foreseen, 30 steps"
    assert danger_caption(SurviveConfig.paper(), 1) == "predicted danger D of the next state"
