"""Insertion (``t6d bench --task insert``): the pick and place of ``--task place``, the goal inside a
tray whose inner footprint is the object's own footprint in its resting pose plus ``--clearance``
millimetres on each side (default 10), with walls as high as the fingers allow (``envs.tray``).
Success: the object rests inside, in the goal's stable pose. ``--clearance 5,10,20`` runs the
sweep: one episode per clearance, the clearance part of the key.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

from benchmark.scenarios.base import GRASP_POLICY_OPTION, GraspingTask, Option
from sim.values import positive_floats


@dataclass(frozen=True)
class Insert(GraspingTask):
    """``clearances`` [mm] per side: an episode's task has one; the command line's several are the
    sweep (:meth:`variants`)."""

    name: ClassVar[str] = "insert"
    summary: ClassVar[str] = ("pick the target and put it into a tray at a seeded goal, the tray's inside its "
                              "footprint + --clearance per side; success: at rest inside")
    options: ClassVar[tuple[Option, ...]] = (
        GRASP_POLICY_OPTION,
        Option("--clearance", type=positive_floats, metavar="MM[,MM...]", field="clearances",
               help="insert: the tray's clearance per side [mm] (default 10); several run the sweep"),)

    clearances: tuple[float, ...] = (10.0,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clearances", tuple(float(c) for c in self.clearances))

    @property
    def clearance_mm(self) -> float:
        return self.clearances[0]

    def variants(self) -> list[Insert]:
        return [replace(self, clearances=(c,)) for c in self.clearances]

    def problem(self, scenario) -> str | None:
        return self.still_single_object(scenario)

    def world_options(self) -> dict[str, Any]:
        from envs.place_goal import PlaceConfig
        from envs.tray import TrayConfig
        from sim.units import mm_to_m

        return {"task": self.task_config(place=PlaceConfig(), tray=TrayConfig(clearance=float(mm_to_m(self.clearance_mm))))}

    def env_key(self) -> tuple:
        return (self.name, self.grasp_policy, self.clearance_mm)

    def record_fields(self) -> dict[str, Any]:
        return {**super().record_fields(), "insert_clearance_mm": self.clearance_mm}

    def key_fragment(self) -> str:
        return f"|task={self.name}|clearance={self.clearance_mm:g}mm" + self.grasp_key()
