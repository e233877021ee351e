"""The pick: one grasp attempt per episode -- plan a grasp at the estimated pose, reach, close,
lift the target 10 cm and hold it (``envs.grasp_execution``); success is the target held."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from benchmark.scenarios.base import GraspingTask


@dataclass(frozen=True)
class Pick(GraspingTask):
    name: ClassVar[str] = "pick"
    summary: ClassVar[str] = "one attempt per episode: lift the target 10 cm and hold it"

    def world_options(self) -> dict[str, Any]:
        return {"task": self.task_config()}

    def env_key(self) -> tuple:
        return (self.grasp_policy,)

    def key_fragment(self) -> str:
        return self.grasp_key()
