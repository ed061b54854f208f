"""Record greedy episodes as a GIF or MP4: the env's own rendering beside the predicted danger of each action.

Frames are composed with Pillow rather than drawn by matplotlib: a matplotlib figure costs ~100 ms a frame,
which makes a 500-step CartPole episode take over a minute; Pillow takes a few milliseconds.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from survive.failure import EpisodeEnd
from survive.plots.state_info import state_info

TAKEN, OTHER, INK, PAPER = (255, 127, 14), (158, 158, 158), (20, 20, 20), (255, 255, 255)
PANEL_WIDTH, HEADER_HEIGHT = 330, 30
GIF_SCREEN_SCALE = 0.6
"""The env's screen is shrunk by this in GIFs: Pillow holds every GIF frame in memory until the file is written."""


def record_video(
    agent: Any,
    path: str | Path,
    episodes: int = 3,
    seed: int | None = None,
    fps: int | None = None,
    env: gym.Env | None = None,
    pass_state: bool = True,
) -> np.ndarray:
    """Play ``episodes`` greedy episodes and write them to ``path`` (.gif or .mp4); returns their returns.

    ``pass_state`` as in :func:`survive.evaluation.evaluate`: predict's state passed back, or dropped.

    Every frame shows the env's ``rgb_array`` rendering and, for each candidate action, the danger the
    planner foresees after it (``agent.planned_dangers``: the worst danger along the closed-loop rollout of
    that first action over the plan horizon; one step for the paper's planner), with the action taken
    highlighted. (A one-step danger contradicted the planner, which decided 30 steps ahead.)

    Args:
        agent: a trained Survive.
        path: the video file; .gif is written by Pillow (the screen at 60%), .mp4 by ffmpeg from imageio-ffmpeg.
        episodes: episodes to play.
        seed: seeds the env's first reset.
        fps: frames per second (default the env's ``render_fps``, else 30).
        env: the env to play in, made with ``render_mode="rgb_array"`` (default a new env of ``agent.env_id``).

    Returns:
        (episodes,) float, the undiscounted return of each episode.
    """
    path = Path(path)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if fps is not None and fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"video must be a .gif or .mp4 file, got {path.name!r}")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # rgb_array frames need no display; SDL would complain
    env = _render_env(agent, env)
    fps = fps or int(env.metadata.get("render_fps") or 30)
    info = state_info(agent.env_id, agent.obs_dim)
    names = (
        agent.actions.candidate_labels()
        if agent.actions.continuous
        else [info.action_name(a) for a in range(agent.actions.n)]
    )
    name = agent.env_id or type(env.unwrapped).__name__

    caption = danger_caption(agent.config, agent.planner.plan_length)
    path.parent.mkdir(parents=True, exist_ok=True)
    sink = _GifSink(path, fps) if suffix == ".gif" else _Mp4Sink(path, fps)
    scale = GIF_SCREEN_SCALE if suffix == ".gif" else 1.0
    returns = np.zeros(episodes)
    try:
        for episode in range(episodes):  # episode i starts from reset(seed + i), as in evaluate()
            obs, _ = env.reset(seed=None if seed is None else seed + episode)
            step, done, status, plan = 0, False, "", None  # plan: predict's state, threaded as in evaluate()
            while not done:
                state = np.asarray(obs, dtype=np.float32)
                action_array, returned = agent.predict(state, state=plan, deterministic=True)
                plan = returned if pass_state else None
                # a Box action is no candidate: its values go in the header and no bar is highlighted
                continuous = agent.actions.continuous
                action = action_array if continuous else int(action_array)
                dangers = agent.planned_dangers(state[None])[0]  # what the planner foresees per first action
                header = f"{name}   episode {episode + 1}/{episodes}   step {step}   return {returns[episode]:g}"
                if continuous:
                    header += "   action " + " ".join(f"{v:+.2f}" for v in np.ravel(action_array))
                details = tuple(_describe(d, v) for d, v in zip(info.dims, state.reshape(-1).tolist()))
                taken = None if continuous else action - agent.actions.start  # bars are numbered from 0
                sink.add(compose_frame(_frame(env), header, names, dangers, taken, scale, details, caption))
                obs, reward, terminated, truncated, step_info = env.step(action)
                returns[episode] += float(reward)
                step += 1
                done = bool(terminated or truncated)
                end = EpisodeEnd(obs, float(reward), bool(terminated), bool(truncated), step_info)
                ended = "terminated" if terminated else "truncated"
                status = f"{ended} ({'a failure' if agent.experience.is_failure(end) else 'not a failure'})"
            header = f"{name}   episode {episode + 1}/{episodes}   {status} after {step} steps"
            details = tuple(
                _describe(d, v) for d, v in zip(info.dims, np.asarray(obs, dtype=np.float32).reshape(-1).tolist())
            )
            last = compose_frame(_frame(env), header, names, dangers, None, scale, details, caption)
            for _ in range(max(1, fps // 2)):  # hold the end of an episode for half a second
                sink.add(last)
    finally:
        sink.close()
    return returns


def compose_frame(
    screen: np.ndarray,
    header: str,
    action_names: list[str],
    dangers: np.ndarray,
    taken: int | None,
    screen_scale: float = 1.0,
    details: tuple[str, ...] = (),
    caption: str = "predicted danger D of the next state",
) -> np.ndarray:
    """One video frame, (height, width, 3) uint8: a header line, the env's screen and a danger bar per action.

    screen: (h, w, 3) the env's rendering, shrunk by ``screen_scale``; dangers: (n_actions,); taken: the action
    highlighted (None for none); details: lines of text under the bars (the state); caption: what the
    bars are. Width and height are
    padded to multiples of 16, as video encoders want.
    """
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(np.ascontiguousarray(screen[..., :3]).astype(np.uint8))
    if screen_scale != 1.0:
        size = (int(image.width * screen_scale), int(image.height * screen_scale))
        image = image.resize(size, Image.Resampling.BILINEAR)
    rows = len(action_names)
    height = max(image.height, 90 + 30 * rows + 18 * len(details)) + HEADER_HEIGHT
    canvas = Image.new("RGB", (_ceil16(image.width + PANEL_WIDTH), _ceil16(height)), PAPER)
    canvas.paste(image, (0, HEADER_HEIGHT))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default(size=14)
    draw.text((8, 7), header, fill=INK, font=font)
    left, top = image.width + 12, HEADER_HEIGHT + 6
    draw.text((left, top), caption, fill=INK, font=font)
    draw.text((left, top + 18), "orange: the action taken", fill=TAKEN if taken is not None else OTHER, font=font)
    label_width = max(int(draw.textlength(name, font=font)) for name in action_names) + 8
    bar_left = left + label_width
    bar_length = max(60, canvas.width - bar_left - 60)
    for a, (label, danger) in enumerate(zip(action_names, dangers)):
        y = top + 44 + 30 * a
        draw.text((left, y + 2), label, fill=INK, font=font)
        draw.rectangle((bar_left, y, bar_left + bar_length, y + 20), outline=(205, 205, 205))
        length = int(round(float(np.clip(danger, 0, 1)) * bar_length))
        if length:
            draw.rectangle((bar_left, y, bar_left + length, y + 20), fill=TAKEN if a == taken else OTHER)
        draw.text((bar_left + bar_length + 6, y + 2), f"{float(danger):.3f}", fill=INK, font=font)
    axis_y = top + 44 + 30 * rows
    for tick in (0.0, 0.5, 1.0):
        x = bar_left + int(tick * bar_length)
        draw.line((x, axis_y, x, axis_y + 4), fill=INK)
        draw.text((x - 6, axis_y + 5), f"{tick:g}", fill=INK, font=font)
    for k, line in enumerate(details):
        draw.text((left, axis_y + 32 + 18 * k), line, fill=(90, 90, 90), font=font)
    return np.asarray(canvas)


FORESEEN = {"max": "worst danger D", "mean": "mean danger D", "survival": "chance of failing"}
"""What a plan's foreseen danger is, per ``plan_score`` (``planning.foreseen_danger``)."""


def danger_caption(config: Any, horizon: int) -> str:
    """The video's label for the danger it shows beside each action: the next state's for the one-step
    planner, else the plan's foreseen danger as ``plan_score`` and ``plan_discount`` score it."""
    if horizon == 1:
        return "predicted danger D of the next state"
    discounted = " (discounted)" if config.plan_discount < 1 else ""
    return f"{FORESEEN[config.plan_score]} foreseen{discounted}, {horizon} steps"


def _describe(dim: Any, value: float) -> str:
    return f"{dim.name} = {value * dim.scale:+.3f} {dim.unit}".rstrip()


def _ceil16(n: int) -> int:
    return -(-n // 16) * 16


def _render_env(agent: Any, env: gym.Env | None) -> gym.Env:
    if env is None:
        from survive.envs import file_env_id, make_env, untrusted_module_message

        if agent.env_id is None:
            raise ValueError(
                "this agent's env has no id to make a rendering copy of; pass env=... made with render_mode='rgb_array'"
            )
        env_id = file_env_id(agent.env_id)  # the id may come from a saved agent's file
        if env_id is None:
            raise ValueError(f"{untrusted_module_message(agent.env_id)}: env=... made with render_mode='rgb_array'")
        env = make_env(env_id, render_mode="rgb_array")
    modes = env.metadata.get("render_modes", [])
    if "rgb_array" not in modes or getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(
            f"env {agent.env_id or type(env.unwrapped).__name__} cannot render rgb_array frames "
            f"(render modes {modes}, render_mode {getattr(env, 'render_mode', None)!r}), so no video can be recorded"
        )
    return env


def _frame(env: gym.Env) -> np.ndarray:
    try:
        frame = env.render()
    except gym.error.DependencyNotInstalled as error:
        raise ValueError(
            f"the env cannot render: {error}. For classic-control envs: pip install 'survive[video]'"
        ) from error
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        raise ValueError(f"env.render() returned {type(frame).__name__}, not an (height, width, 3) rgb_array frame")
    return frame


class _GifSink:
    """Frames to a looping GIF: shrunk, mapped to the web palette as they arrive, written on close."""

    def __init__(self, path: Path, fps: int) -> None:
        self.path, self.fps = path, fps
        self.frames: list[Any] = []

    def add(self, frame: np.ndarray) -> None:
        from PIL import Image

        image = Image.fromarray(frame)
        self.frames.append(image.convert("P", palette=Image.Palette.WEB, dither=Image.Dither.NONE))

    def close(self) -> None:
        if self.frames:
            duration = max(
                20, int(round(1000 / self.fps, -1))
            )  # GIF delays are whole hundredths; browsers floor to 20 ms
            self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:], duration=duration, loop=0)
        self.frames = []


class _Mp4Sink:
    """Frames to an H.264 MP4 through imageio-ffmpeg's bundled ffmpeg, streamed as they arrive."""

    def __init__(self, path: Path, fps: int) -> None:
        try:
            import imageio_ffmpeg
        except ImportError:
            raise ValueError(
                "writing .mp4 needs imageio-ffmpeg: pip install 'survive[video]', or write a .gif instead"
            ) from None
        self.path, self.fps, self._module = path, fps, imageio_ffmpeg
        self._writer: Any = None

    def add(self, frame: np.ndarray) -> None:
        if self._writer is None:
            self._writer = self._module.write_frames(
                str(self.path), (frame.shape[1], frame.shape[0]), fps=self.fps, codec="libx264", quality=7
            )
            self._writer.send(None)
        self._writer.send(np.ascontiguousarray(frame).tobytes())

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
