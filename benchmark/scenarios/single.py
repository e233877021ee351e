"""The single-object scene: the target alone on the table, at rest in one of its stable poses
(``envs.world.GraspWorld.build``); one episode per (estimator, object, seed), and the estimator is
told scene_id = obj_id, im_id = seed (``t6d bench export``'s mapping)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

from benchmark.scenarios.base import SceneKind, Task


@dataclass(frozen=True)
class SingleObject(SceneKind):
    """``obj_id``: the target's BOP id (-1 in a template the grid fills per object)."""

    name: ClassVar[str] = "single"
    summary: ClassVar[str] = ("the target alone on the table in a stable pose, one episode per (estimator, object, "
                              "seed)")

    obj_id: int = -1

    def __post_init__(self) -> None:
        object.__setattr__(self, "obj_id", int(self.obj_id))

    def for_objects(self, obj_ids: list[int]) -> list[SceneKind]:
        return [replace(self, obj_id=int(o)) for o in obj_ids]

    def incomplete(self) -> str | None:
        return None if self.obj_id >= 0 else "a single-object episode needs its object's BOP id"

    def objects(self) -> tuple[int, ...]:
        return (self.obj_id,)

    def world_options(self) -> dict[str, Any]:
        return {"scene_kind": self.name}

    def reset_args(self, seed: int) -> dict[str, Any]:
        return {"seed": seed, "options": {"target_obj_id": self.obj_id}}

    def frame_id(self, seed: int) -> tuple[int, int]:
        return self.obj_id, seed

    def key_head(self, task: Task) -> str:
        return str(self.obj_id)

    def identity_fields(self, seed: int) -> dict[str, Any]:
        return {"scene": self.name, "scene_seed": None}

    def describe_grid(self, n_estimators: int, obj_ids: list[int], n_seeds: int, task: Task) -> str:
        return (f"{n_estimators * len(obj_ids) * n_seeds} episodes: {n_estimators} estimators x {len(obj_ids)} "
                f"objects x {n_seeds} seeds")
