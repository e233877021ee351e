"""The target's motion (``envs.motion``): still, carried by a belt at V m/s from the first image on
(``slide:V``), or given V m/s once at a seeded moment of the approach (``push:V``)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, ClassVar

from benchmark.scenarios.base import Option, Part
from envs.errors import EnvConfigError
from envs.motion import TargetMotion


def motion_label(text: str) -> str:
    """``--motion``'s text -> the motion's one label (``slide:0.05``), or a one-line
    ``argparse.ArgumentTypeError``."""
    try:
        return TargetMotion.parse(text).label
    except EnvConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


@dataclass(frozen=True)
class Motion(Part):
    """``label``: an ``envs.motion.TargetMotion`` label (``none``, ``slide:V``, ``push:V``; V [m/s])."""

    kind: ClassVar[str] = "motion"
    name: ClassVar[str] = "motion"
    options: ClassVar[tuple[Option, ...]] = (
        Option("--motion", type=motion_label, metavar="none|slide:V|push:V", field="label",
               help="the target: still (default), carried by a belt at V m/s from the first image on (slide:V), or "
                    "given V m/s once at a seeded moment of the approach (push:V); envs.motion; single scenes"),)

    label: str = "none"

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "label", self.target_motion.label)  # one spelling per motion
        except EnvConfigError as e:
            raise ValueError(str(e)) from None

    @property
    def target_motion(self) -> TargetMotion:
        return TargetMotion.parse(self.label)

    @property
    def moves(self) -> bool:
        return self.target_motion.moves

    def problem(self, scenario) -> str | None:
        if self.moves and scenario.scene.many_objects:
            return "a moving target (motion) is for scene single"
        return None

    def key_fragment(self) -> str:
        return f"|motion={self.label}" if self.label != "none" else ""

    def record_fields(self) -> dict[str, Any]:
        return {"motion": self.label, "motion_speed": self.target_motion.speed}
