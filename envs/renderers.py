"""The renderers of one world's scenes, and the OpenGL contexts' lifetime in one place: the scene
camera's, one per wrist image size, and the free viewer's.

A ``mujoco.Renderer`` (an OpenGL context) is kept across scenes and rebound to each new model (a
new ``MjrContext`` per model, ``sim.render.rebind_renderer``), since making a context costs more
than drawing a frame; where this mujoco's Renderer cannot be rebound (``sim.render.can_rebind``)
each scene gets its own context, with one warning: only a speed-up is lost, the images are the
same. The viewer (``render_mode`` frames, not the estimator's camera) is per scene.

EGL state does not survive ``fork``: :func:`check_not_forked_after_rendering` raises instead of
hanging when a process forked from one that had rendered makes its first context.
"""

from __future__ import annotations

import logging
import os
from typing import Any

from envs.errors import EnvConfigError
from envs.robot_scene import VIEWER_CAMERA
from sim.render import SceneRenderer

log = logging.getLogger(__name__)

# The process that first made an OpenGL context through a RendererPool. A forked child inherits
# this value (and the EGL state, in which its first context hangs for ever); a spawned or
# forkserver child starts with None.
_RENDERING_PID: int | None = None


def check_not_forked_after_rendering() -> None:
    """Raise instead of hanging when this process was forked from one that had rendered with
    EGL (``gymnasium.make_vec(..., vectorization_mode="async")`` forks on Linux); else note
    that this process renders."""
    global _RENDERING_PID
    pid = os.getpid()
    if _RENDERING_PID not in (None, pid) and os.environ.get("MUJOCO_GL", "egl") == "egl":
        raise EnvConfigError(
            f"this process ({pid}) was forked from process {_RENDERING_PID} after it had rendered with EGL, "
            "where a new OpenGL context hangs: use gymnasium.make_vec(id, num_envs) (forkserver workers, "
            "envs.vector) or vector_kwargs={'context': 'forkserver'}")
    _RENDERING_PID = pid


class RendererPool:
    """The scene camera's renderer of the current scene (:attr:`scene`), the wrist camera's by image
    size, the viewer (``shadows``: the lights cast shadows, as the world's config says when asked)."""

    def __init__(self) -> None:
        self.scene: SceneRenderer | None = None
        self._gl: Any = None  # the scene camera's mujoco.Renderer kept across scenes; False: cannot rebind
        self._gl_wrist: dict[str, Any] = {}  # a mujoco.Renderer per wrist image size, kept across scenes
        self._wrist: dict[str, SceneRenderer] = {}  # the current scene's, by wrist image size
        self._viewer = None

    def for_scene(self, scene, shadows: bool = True) -> SceneRenderer:
        """The scene camera's renderer of ``scene`` (the previous scene's closed, its context kept)."""
        if self.scene is not None:
            self.scene.close()
        check_not_forked_after_rendering()
        if self._gl is None:
            import mujoco

            from sim.render import can_rebind

            renderer = mujoco.Renderer(scene.model, height=scene.intrinsics.height, width=scene.intrinsics.width)
            if can_rebind(renderer):
                self._gl = renderer
            else:
                renderer.close()
                self._gl = False
                log.warning("mujoco %s: its Renderer cannot be rebound to another model; a new OpenGL context per "
                            "scene", mujoco.__version__)
        self.scene = SceneRenderer(scene, shadows=shadows, renderer=self._gl or None)
        return self.scene

    def wrist(self, scene, size: str, intr, shadows: bool = True) -> SceneRenderer:
        """A renderer of ``scene`` for the wrist camera's images of ``size`` (intrinsics ``intr``),
        one per scene and size, its context kept across scenes under ``size``."""
        r = self._wrist.get(size)
        if r is not None and r.scene is scene:
            return r
        if r is not None:
            r.close()
        if self._gl is False:  # this mujoco cannot rebind
            r = SceneRenderer(scene, shadows=shadows)
        else:
            import mujoco

            if size not in self._gl_wrist:
                self._gl_wrist[size] = mujoco.Renderer(scene.model, height=intr.height, width=intr.width)
            r = SceneRenderer(scene, shadows=shadows, renderer=self._gl_wrist[size])
        self._wrist[size] = r
        return r

    def viewer(self, scene, width: int, height: int):
        """The free viewer camera's image of ``scene`` ((H, W, 3) uint8), its renderer made once per scene."""
        import mujoco

        if self._viewer is None:
            check_not_forked_after_rendering()
            self._viewer = mujoco.Renderer(scene.model, height=height, width=width)
        self._viewer.update_scene(scene.data, camera=VIEWER_CAMERA)
        return self._viewer.render().copy()

    def close_scene(self) -> None:
        """Close the current scene's renderers (the contexts kept across scenes stay)."""
        if self.scene is not None:
            self.scene.close()
            self.scene = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        for r in self._wrist.values():
            r.close()
        self._wrist = {}

    def close(self) -> None:
        """:meth:`close_scene`, and free the contexts kept across scenes."""
        self.close_scene()
        if self._gl:
            self._gl.close()
        self._gl = None
        for gl in self._gl_wrist.values():
            gl.close()
        self._gl_wrist = {}
