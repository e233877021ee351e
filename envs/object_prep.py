"""What the envs compute once per object and keep: its grasp set, centre of mass and stable resting
poses (those admitting a grasp first), in a least-recently-used cache per world."""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from envs.errors import GraspSetError
from envs.grasp_sets import GraspSet, GraspSetConfig, RankConfig, grasp_set_for, report_ungraspable
from envs.robots.geometry import ROBOTIQ_2F85, HandGeometry
from envs.placement import PlacementConfig, admissible_stable_poses
from sim.stable_poses import StablePose, center_of_mass, stable_poses


@dataclass
class ObjectPrep:
    """Per-object data computed once: grasp set (None: the gripper cannot grasp it), centre of mass
    [m, model frame], stable poses (admissible first), and whether any admits a grasp."""

    grasps: GraspSet | None
    com: np.ndarray
    poses: list[StablePose]
    admits_grasp: bool


def prepare(obj, grasp_set: GraspSetConfig, placement: PlacementConfig, rank: RankConfig, collision,
            hand: HandGeometry = ROBOTIQ_2F85) -> ObjectPrep:
    """``obj``'s :class:`ObjectPrep` for the gripper ``hand`` (``collision``: the scene's collision
    geometry setting, which the centre of mass is computed for); an object without a grasp set is
    reported once."""
    com = center_of_mass(obj, collision)
    try:
        gs = grasp_set_for(obj, grasp_set, hand)
    except GraspSetError as e:
        report_ungraspable(e, obj.name)
        gs = None
    every = stable_poses(obj, 0.0)  # computed once: the filters below only threshold it
    frequent = [sp for sp in every if sp.probability >= placement.min_probability]
    adm = admissible_stable_poses(obj, gs, com, placement, rank, frequent) if gs is not None else []
    return ObjectPrep(gs, com, adm or frequent or every, bool(adm))


class ObjectPrepCache:
    """The :class:`ObjectPrep` of recently used objects by BOP id, least recently used evicted
    beyond the size each lookup gives (a world's ``config.prep_cache_size``)."""

    def __init__(self) -> None:
        self._entries: OrderedDict[int, ObjectPrep] = OrderedDict()

    def get(self, obj_id: int, make, size: int) -> ObjectPrep:
        """The entry of ``obj_id``, made by ``make()`` on a miss."""
        if obj_id in self._entries:
            self._entries.move_to_end(obj_id)
        else:
            self._entries[obj_id] = make()
            while len(self._entries) > size:
                self._entries.popitem(last=False)
        return self._entries[obj_id]
