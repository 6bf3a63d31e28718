"""``rlcore play MODEL --env ENV_ID``: watch a saved learner act with its greedy policy.

The learner is loaded by :func:`rlcore.cli.evaluate.load_learner` (the one trust boundary
of ``rlcore evaluate``) and acts with ``predict``, episode after episode:

- without ``--out``, in the terminal, for envs with a text rendering (``render_mode="ansi"``:
  FrozenLake, CliffWalking, Taxi, rlcore's hallway as a strip of cells, ...): each frame,
  with the step's state, action and reward, paced at ``--fps`` when the output is a terminal;
- with ``--out FILE.gif`` (written with Pillow) or ``--out FILE.mp4`` (needs imageio with
  ffmpeg), as an animation, for envs that render frames (``render_mode="rgb_array"``;
  FrozenLake's needs pygame).

Episodes follow ``rlcore evaluate``'s seed rule: the first reset uses ``--seed`` (default
0), later ones continue the env's generator, so ``rlcore play MODEL --seed S`` shows the
first episodes of ``rlcore evaluate MODEL --seed S``. An episode longer than
``--max-steps`` is cut there.
"""

from __future__ import annotations

import io
import os
import re
import sys
import time
import warnings
from collections.abc import Callable
from importlib.util import find_spec
from pathlib import Path
from typing import Any

import click
import gymnasium as gym
import numpy as np

from rlcore.cli.environments import check_output_file, make_env, parse_env_kwargs
from rlcore.cli.evaluate import EVAL_SEED, load_learner
from rlcore.cli.intervals import number_text
from rlcore.envs import TabularEnv, action_arrows
from rlcore.saving import atomic_write_bytes

__all__ = ["FRAME_MEMORY_LIMIT", "WRITERS", "play"]

#: The most memory the frames of an animation may hold before it is written.
FRAME_MEMORY_LIMIT = 2**30
#: Text that a toy-text env highlights with a background colour (Gymnasium's ``colorize``):
#: the agent's cell. Where colours are not shown (a pipe, a file) it is drawn as ``@``.
_HIGHLIGHT = re.compile(r"\x1b\[(?:\d+;)*4[0-7](?:;\d+)*m(.*?)\x1b\[0m")


def _write_gif(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """An endlessly looping GIF, written atomically (Pillow: no other dependency)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=max(1, round(1000 / fps)), loop=0)
    atomic_write_bytes(path, buffer.getvalue())


def _write_mp4(path: Path, frames: list[np.ndarray], fps: float) -> None:
    """An H.264 MP4 by imageio's ffmpeg writer, to a temporary file renamed into place."""
    import imageio.v2 as imageio

    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp.mp4")
    try:
        imageio.mimwrite(temporary, frames, fps=fps, macro_block_size=2)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _mp4_available() -> None:
    if find_spec("imageio") is None or find_spec("imageio_ffmpeg") is None:
        raise click.ClickException(
            "--out: an .mp4 needs imageio with ffmpeg (pip install imageio imageio-ffmpeg); "
            "a .gif needs nothing more"
        )


#: Animation writers by file suffix: (writer, check that its dependencies are installed).
WRITERS: dict[str, tuple[Callable[[Path, list[np.ndarray], float], None], Callable[[], None]]] = {
    ".gif": (_write_gif, lambda: None),
    ".mp4": (_write_mp4, _mp4_available),
}


def _render_mode(env: gym.Env[Any, Any], env_id: str, out: Path | None) -> str:
    """``"rgb_array"`` with ``--out``, else ``"ansi"``; one line when the env cannot do it."""
    modes = list(env.metadata.get("render_modes") or [])
    listed = ", ".join(modes) or "none"
    if out is not None:
        if "rgb_array" not in modes:
            hint = "; drop --out to play it in the terminal" if "ansi" in modes else ""
            raise click.ClickException(
                f"{env_id} renders no frames (its render modes: {listed}){hint}"
            )
        return "rgb_array"
    if "ansi" not in modes:
        hint = "; give --out FILE.gif to write its frames" if "rgb_array" in modes else ""
        raise click.ClickException(
            f"{env_id} has no text rendering (its render modes: {listed}){hint}"
        )
    return "ansi"


def _action_name(env: gym.Env[Any, Any], action: Any) -> str:
    unwrapped = env.unwrapped
    names = unwrapped.mdp.action_names if isinstance(unwrapped, TabularEnv) else None
    arrows = action_arrows(env)
    if isinstance(action, (int, np.integer)):
        if names:
            return str(names[int(action)])
        if arrows:
            return f"{int(action)} ({arrows[int(action)]})"
    return str(action)


class _Show:
    """Where the frames go: printed (text, paced in a terminal) or kept for the animation."""

    def __init__(self, mode: str, fps: float) -> None:
        self.mode, self.fps = mode, fps
        self.frames: list[np.ndarray] = []
        self.bytes = 0
        self.terminal = sys.stdout.isatty()

    def __call__(self, env: gym.Env[Any, Any], caption: str) -> None:
        frame = env.render()
        if self.mode == "ansi":
            text = str(frame).strip("\n")
            if not self.terminal:
                text = _HIGHLIGHT.sub(lambda match: "@" * len(match.group(1)), text)
            click.echo(caption)
            click.echo(text)
            if self.terminal:
                time.sleep(1 / self.fps)
            return
        if not isinstance(frame, np.ndarray):
            raise click.ClickException(f"the env rendered {type(frame).__name__}, not a frame")
        self.bytes += frame.nbytes
        if self.bytes > FRAME_MEMORY_LIMIT:
            raise click.ClickException(
                f"the frames passed {FRAME_MEMORY_LIMIT / 2**30:.0f} GiB after "
                f"{len(self.frames)} frames: lower --episodes or --max-steps"
            )
        self.frames.append(np.ascontiguousarray(frame, dtype=np.uint8))


def _episode(
    learner: Any, env: gym.Env[Any, Any], show: _Show, seed: int | None, max_steps: int
) -> tuple[float, int, str]:
    """One greedy episode, shown; its undiscounted return, length and how it ended."""
    observation, _ = env.reset(seed=seed)
    show(env, f"reset: state {observation}")
    total, steps, ending = 0.0, 0, ""
    while not ending:
        action = learner.predict(observation)
        observation, reward, terminated, truncated, _ = env.step(action)
        total, steps = total + float(reward), steps + 1
        show(env, f"step {steps}: action {_action_name(env, action)}, reward "
                  f"{number_text(float(reward))}, state {observation}")
        if terminated:
            ending = "terminated"
        elif truncated:
            ending = "truncated by the env's time limit"
        elif steps >= max_steps:
            ending = f"cut at --max-steps {max_steps}"
    return total, steps, ending


def _render_errors(env_id: str, error: Exception) -> click.ClickException:
    """A rendering dependency that is missing (pygame for toy-text frames), in one line."""
    detail = str(error).splitlines()[0] if str(error) else type(error).__name__
    return click.ClickException(f"{env_id} cannot render: {detail}")


@click.command()
@click.argument("model", type=click.Path(exists=True, dir_okay=False))
@click.option("--env", "env_id", required=True, help="A Gymnasium id, e.g. FrozenLake-v1.")
@click.option("--env-kwarg", "env_kwargs", multiple=True, metavar="KEY=VALUE",
              help="Keyword argument for gymnasium.make (repeatable).")
@click.option("--episodes", type=click.IntRange(min=1), default=1, show_default=True,
              help="Greedy episodes to show.")
@click.option("--seed", type=click.IntRange(min=0), default=EVAL_SEED, show_default=True,
              help="Evaluation seed: the first episode's reset seed, as rlcore evaluate's.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the episodes as an animation, FILE.gif or FILE.mp4 (the env's "
              "rgb_array frames), instead of printing them.")
@click.option("--max-steps", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Cut an episode after this many steps.")
@click.option("--fps", type=click.FloatRange(min=0.1), default=None,
              help="Frames per second of the animation, and of the printed frames in a "
              "terminal (default: the env's render_fps, else 4).")
def play(
    model: str, env_id: str, env_kwargs: tuple[str, ...], episodes: int, seed: int,
    out: Path | None, max_steps: int, fps: float | None,
) -> None:
    """Show the learner saved in MODEL acting greedily on ENV_ID, in the terminal or as a GIF.

    Text-rendered envs (FrozenLake, the hallway, ...) play in the terminal; with --out
    FILE.gif (or .mp4, with imageio and ffmpeg) the env's frames are written instead.
    """
    writer = _writer(out)
    kwargs = parse_env_kwargs(env_kwargs)
    if "render_mode" in kwargs:
        raise click.ClickException(
            "--env-kwarg render_mode: play chooses it (ansi in the terminal, rgb_array with --out)"
        )
    env = make_env(env_id, kwargs)
    learner = load_learner(model, env_id, kwargs)
    mode = _render_mode(env, env_id, out)
    if mode == "rgb_array":
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # pygame renders off-screen
    shown = make_env(env_id, {**kwargs, "render_mode": mode})
    show = _Show(mode, float(fps or shown.metadata.get("render_fps") or 4))
    with warnings.catch_warnings():  # Gymnasium's checker: envs that declare no render fps
        warnings.filterwarnings("ignore", message=".*render fps", category=UserWarning)
        try:  # a renderer that is not installed (pygame) is found before anything is shown
            shown.reset(seed=seed)
            shown.render()
        except gym.error.DependencyNotInstalled as error:
            raise _render_errors(env_id, error) from None
        plural = "" if episodes == 1 else "s"
        click.echo(f"{type(learner).__name__} from {model} on {env_id}: {episodes} "
                   f"episode{plural} from evaluation seed {seed}, greedy actions")
        _play(learner, shown, show, episodes, seed, max_steps)
    shown.close()
    if writer is not None and out is not None:
        writer(out, show.frames, show.fps)
        click.echo(f"wrote {out} ({len(show.frames)} frames at {show.fps:g} fps)")


def _writer(out: Path | None) -> Callable[[Path, list[np.ndarray], float], None] | None:
    """The writer of ``--out``, checked before any work (suffix, dependencies, folder)."""
    if out is None:
        return None
    if out.suffix.lower() not in WRITERS:
        raise click.ClickException(f"--out {str(out)!r}: write a {' or '.join(WRITERS)} file")
    writer, available = WRITERS[out.suffix.lower()]
    available()
    check_output_file(out, "--out")
    return writer


def _play(
    learner: Any, env: gym.Env[Any, Any], show: _Show, episodes: int, seed: int, max_steps: int
) -> None:
    """The episodes, each summed up in a line; the first reset is ``seed``'s (the same start)."""
    for episode in range(episodes):
        total, steps, ending = _episode(
            learner, env, show, seed if episode == 0 else None, max_steps
        )
        click.echo(f"episode {episode + 1}: undiscounted return {number_text(total)}, "
                   f"{steps} steps, {ending}")
        if show.mode == "ansi" and episode + 1 < episodes:
            click.echo("")
