"""How an attempt uses its estimator (``envs.closed_loop``): the open loop plans once from the
first image's estimate and executes blind; the closed loop estimates a frame of its camera every
1/``replan_hz`` s of sim time during the reach (not faster than estimates return) and re-plans when
the target moved."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from benchmark.scenarios.base import Loop, Option
from envs.closed_loop import CAMERAS, FILTERS, LoopConfig
from envs.errors import EnvConfigError
from envs.robots.wrist_camera import DEFAULT_WRIST_IMAGE, WRIST_IMAGES
from sim.values import positive_float

DEFAULT_REPLAN_HZ = 10.0  # the closed loop's frames per second of sim time when the run does not say


@dataclass(frozen=True)
class OpenLoop(Loop):
    name: ClassVar[str] = "open"
    camera: ClassVar[str] = "scene"  # the first image is the scene camera's
    summary: ClassVar[str] = "the grasp is planned from the first image's estimate and executed blind"

    def loop_config(self, latency_s: float) -> LoopConfig:
        return LoopConfig(loop="open", latency=float(latency_s))

    def record_fields(self) -> dict[str, Any]:
        return {"loop": self.name, "camera": "scene", "wrist_image": None, "replan_hz": None, "filter": "none"}


@dataclass(frozen=True)
class ClosedLoop(Loop):
    """``camera``: the fixed scene camera or the RealSense D405 on the gripper
    (``envs.robots.wrist_camera``; the first estimate is always the scene camera's), ``wrist_image``
    its image size, ``replan_hz`` frames per second of sim time [Hz], ``filter``: ``none`` (the last
    estimate) or ``cv`` (a constant-velocity Kalman filter predicting over the latency)."""

    name: ClassVar[str] = "closed"
    closed: ClassVar[bool] = True
    summary: ClassVar[str] = ("during the reach a frame of --camera is estimated every 1/--replan-hz s of sim time "
                              "(not faster than estimates return), and the grasp re-planned when the target moved")
    options: ClassVar[tuple[Option, ...]] = (
        Option("--camera", choices=CAMERAS,
               help="closed loop: the fixed scene camera (default) or the RealSense D405 on the gripper "
                    "(envs.robots.wrist_camera); the first estimate is always the scene camera's image"),
        Option("--wrist-image", choices=tuple(sorted(WRIST_IMAGES)),
               help="--camera wrist: the D405's image, binned 2x2 to 320x240 (default: a fifth of the full "
                    "size's rendering time) or its full 640x480 stream"),
        Option("--replan-hz", type=positive_float, metavar="H",
               help=f"closed loop: frames per second of sim time (default {DEFAULT_REPLAN_HZ:g})"),
        Option("--filter", choices=FILTERS,
               help="closed loop: none (the last estimate, default) or cv (a constant-velocity Kalman filter on the "
                    "target's position, its rotation smoothed on SO(3), predicting over the latency)"),
    )

    camera: str = "scene"
    wrist_image: str = DEFAULT_WRIST_IMAGE
    replan_hz: float = DEFAULT_REPLAN_HZ
    filter: str = "none"

    def __post_init__(self) -> None:
        object.__setattr__(self, "replan_hz", float(self.replan_hz))
        try:
            self.loop_config(0.0)
        except EnvConfigError as e:
            raise ValueError(str(e)) from None

    @classmethod
    def from_options(cls, values: dict[str, Any]) -> ClosedLoop:
        if "wrist_image" in values and values.get("camera") != "wrist":
            raise ValueError("--wrist-image is for --camera wrist")
        return cls(**values)

    def loop_config(self, latency_s: float) -> LoopConfig:
        return LoopConfig(loop="closed", camera=self.camera, wrist_image=self.wrist_image, replan_hz=self.replan_hz,
                          latency=float(latency_s), filter=self.filter)

    def problem(self, scenario) -> str | None:
        if scenario.scene.many_objects:
            return "loop closed is for scene single (one object: the loop follows it)"
        return None

    def key_fragment(self) -> str:
        camera = f"wrist-{self.wrist_image}" if self.camera == "wrist" else self.camera
        return f"|closed:{camera}@{self.replan_hz:g}Hz" + (f"|filter={self.filter}" if self.filter != "none" else "")

    def record_fields(self) -> dict[str, Any]:
        return {"loop": self.name, "camera": self.camera,
                "wrist_image": self.wrist_image if self.camera == "wrist" else None,
                "replan_hz": self.replan_hz, "filter": self.filter}
