"""Episode videos when moviepy is installed (the ``video`` extra), else a PNG frame dump.

- ``render_mode="rgb_array"`` (one viewer frame per step, the low-level env): Gymnasium's
  ``RecordVideo``.
- ``render_mode="rgb_array_list"`` (the task env, whose single step is a whole grasp):
  ``RecordVideo`` would keep only the last frame of each step's list, so :class:`EpisodeVideo`
  collects every frame of the episode and writes it with Gymnasium's ``save_video`` at the end.
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np


class FrameDump(gym.Wrapper):
    """Writes every rendered frame of every episode to ``folder/episode-XXXXXX/frame-XXXXXX.png``."""

    def __init__(self, env: gym.Env, folder: str | os.PathLike) -> None:
        super().__init__(env)
        if env.render_mode not in ("rgb_array", "rgb_array_list"):
            raise gym.error.Error(f"FrameDump needs render_mode 'rgb_array' or 'rgb_array_list', found {env.render_mode!r}")
        self.folder = Path(folder)
        self.episode = -1
        self._n = 0

    def _dump(self) -> None:
        import cv2

        out = self.env.render()
        frames = out if isinstance(out, list) else [out]
        d = self.folder / f"episode-{self.episode:06d}"
        d.mkdir(parents=True, exist_ok=True)
        for f in frames:
            if f is None:
                continue
            cv2.imwrite(str(d / f"frame-{self._n:06d}.png"), np.ascontiguousarray(f[..., ::-1]))
            self._n += 1

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self.episode += 1
        self._n = 0
        self._dump()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._dump()
        return out


class EpisodeVideo(gym.Wrapper):
    """One MP4 per episode of an ``rgb_array_list`` env: ``folder/<name_prefix>-episode-<i>.mp4``
    at the env's ``metadata["render_fps"]`` (Gymnasium's ``save_video`` naming)."""

    def __init__(self, env: gym.Env, folder: str | os.PathLike, name_prefix: str = "rl-video") -> None:
        super().__init__(env)
        if env.render_mode != "rgb_array_list":
            raise gym.error.Error(f"EpisodeVideo needs render_mode 'rgb_array_list', found {env.render_mode!r}")
        self.folder, self.name_prefix = str(folder), name_prefix
        self.episode = -1
        self._frames: list[np.ndarray] = []

    def _collect(self) -> None:
        self._frames += [f for f in (self.env.render() or []) if f is not None]

    def _write(self) -> None:
        from gymnasium.utils.save_video import save_video

        if self._frames:
            save_video(self._frames, self.folder, episode_trigger=lambda _: True, name_prefix=self.name_prefix,
                       episode_index=self.episode, fps=self.env.metadata.get("render_fps", 25))
        self._frames = []

    def reset(self, **kwargs):
        if self._frames:  # an episode left unfinished
            self._write()
        out = self.env.reset(**kwargs)
        self.episode += 1
        self._collect()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._collect()
        if out[2] or out[3]:
            self._write()
        return out

    def close(self) -> None:
        if self._frames:
            self._write()
        super().close()


def record_episodes(env: gym.Env, folder: str | os.PathLike, **kwargs) -> gym.Wrapper:
    """Videos in ``folder`` if a video encoder (moviepy) is importable -- ``EpisodeVideo`` for an
    ``rgb_array_list`` env, else ``RecordVideo(env, folder, **kwargs)`` -- otherwise
    :class:`FrameDump` (PNG files)."""
    try:
        import moviepy  # noqa: F401
    except ImportError:
        return FrameDump(env, folder)
    if env.render_mode == "rgb_array_list":
        return EpisodeVideo(env, folder, **kwargs)
    from gymnasium.wrappers import RecordVideo

    return RecordVideo(env, str(folder), **kwargs)
