"""Pick and place (``t6d bench --task place``): pick the target, carry it and put it down at a goal
pose on the table -- the stable pose it started in, turned by a seeded yaw and moved 15-25 cm
(``envs.place_goal``), the same for every estimator -- placing from the robot's belief: the
in-hand pose is the one implied by the estimate at grasp time (``envs.place_execution``).

A failed pick keeps its outcome; a place ends ``placed``, ``toppled``, ``dropped`` or ``collision``
(``envs.outcome.place_verdict``). Every record states the final error to the goal -- the model
centre's position on the table [mm], yaw modulo the object's symmetry and tilt [deg] -- and whether
it is within 5 mm / 5 deg, 10 mm / 10 deg, 20 mm / 20 deg; success is ``placed`` within 10 mm /
10 deg (the headline), and the report shows any tolerance without re-running, so the tolerance is
not part of the key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from benchmark.scenarios.base import GraspingTask


@dataclass(frozen=True)
class Place(GraspingTask):
    name: ClassVar[str] = "place"
    summary: ClassVar[str] = ("pick the target and put it down at a seeded goal pose 15-25 cm away, turned; success: "
                              "placed within 10 mm / 10 deg")

    def problem(self, scenario) -> str | None:
        return self.still_single_object(scenario)

    def world_options(self) -> dict[str, Any]:
        from envs.place_goal import PlaceConfig

        return {"task": self.task_config(place=PlaceConfig())}

    def env_key(self) -> tuple:
        return (self.name, self.grasp_policy)

    def key_fragment(self) -> str:
        return f"|task={self.name}" + self.grasp_key()
