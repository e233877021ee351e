"""Clutter piles: YCB-Video-like heaps of objects that touch and hide each other, the rule that
picks the target among them, and a pile's state between the picks of a table-clearing run.

A pile (``envs.world.GraspWorld.build_pile``): ``ClutterConfig.n_objects`` objects drawn from
the pool without replacement (at most one instance of each, as in YCB-Video; a smaller pool caps
the pile at its size), dropped at random orientations over a square of half side
``half_extent`` [m] around the table centre (``sim.scene.drop_poses``: no two start in contact,
crowded ones are stacked), settled by physics (stacking, leaning and contact allowed); objects
that fall off the table are dropped from the scene, the rest re-settled. The scene camera is
then aimed at the pile's centre from the benchmark's viewpoint distribution.

The target rule (:func:`eligible_targets`): an object may be the target when at least
``min_visib_fract`` of it is visible in the scene camera (BOP's ``visib_fract``, as
``sim.render`` computes it for ``sim.bop``) **and** it admits at least ``min_grasps``
collision-free grasps in its true pose (``envs.obstacles``: the gripper clears every other
object at the grasp and along its approach, with the true poses of all of them), each within the
centre-of-mass moment bound of ``envs.placement.PlacementConfig.max_com_moment``. The target is
drawn (seeded) among those; a pile with none is redrawn, and the redraws are counted.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from envs.errors import EnvConfigError
from envs.grasp_sets import RankConfig
from envs.obstacles import ObstacleConfig
from sim.pose import Pose

CLUTTER_OBJECTS = (4, 8)  # the default pile size range (t6d bench --clutter-objects)
MAX_CLUTTER_OBJECTS = 10  # sim.scene's limit of objects per scene


@dataclass(frozen=True)
class ClutterConfig:
    """Clutter piles and planning among neighbours (lengths [m]).

    n_objects: inclusive range of the pile size (capped by the pool's size).
    half_extent: the drop area is the square +-this around the table centre (0.15: ~30 x 30 cm).
    min_visib_fract: the target rule's visibility bound (BOP ``visib_fract``).
    min_grasps: collision-free grasps (in the true pose) the target must admit.
    max_redraws: piles drawn after the first before giving up (a clear error: the pool has no
        object that can be grasped among the others).
    rank: the grasp ranking in clutter: any approach from above the table plane (approach z
        component <= 0, so a leaning or stacked object can be taken from the side), ranked as on
        a bare table.
    obstacles: the collision scene of an estimated episode (``envs.obstacles``).
    rolling_friction: the objects' rolling friction [m] once the pile has settled, for the whole
        episode -- the value it settled with (``sim.scene.SceneConfig.settle_rolling_friction``).
        With the single scene's 0.0001 a settled pile does not stay put: cans, markers, bottles
        and bricks lying on their sides or on one another rolled 10-104 mm in 3 s with nothing
        touching them (6 piles of 4-8 YCB objects; 1-6 mm with 0.01), so the oracle's grasps
        arrived where the target had been. A single target rests in one of its stable poses on
        the flat table and keeps today's value.
    """

    n_objects: tuple[int, int] = CLUTTER_OBJECTS
    half_extent: float = 0.15
    min_visib_fract: float = 0.3
    min_grasps: int = 1
    max_redraws: int = 30
    rank: RankConfig = field(default_factory=lambda: RankConfig(max_approach_up=0.0))
    rolling_friction: float = 0.01
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)

    def __post_init__(self) -> None:
        lo, hi = self.n_objects
        if not 1 <= lo <= hi <= MAX_CLUTTER_OBJECTS:
            raise EnvConfigError(f"clutter objects must satisfy 1 <= min <= max <= {MAX_CLUTTER_OBJECTS}, "
                                 f"found {lo},{hi}")
        if not 0.0 <= self.min_visib_fract <= 1.0:
            raise EnvConfigError(f"min_visib_fract must lie in [0, 1], found {self.min_visib_fract}")


def touching(data, model, geom_instance: np.ndarray, k: int) -> set[int]:
    """Instances in contact with instance ``k`` in ``data``'s current contacts."""
    out: set[int] = set()
    n = len(geom_instance)
    for i in range(data.ncon):
        c = data.contact[i]
        a = int(geom_instance[c.geom1]) if c.geom1 < n else -1
        b = int(geom_instance[c.geom2]) if c.geom2 < n else -1
        if a == k and b >= 0 and b != k:
            out.add(b)
        elif b == k and a >= 0 and a != k:
            out.add(a)
    return out


@dataclass(frozen=True)
class PileState:
    """A settled pile between two picks of a clearing run, exactly as the next pick starts from
    it (JSON round trip: floats are written with ``repr``, so a resumed run rebuilds the same
    model). ``obj_ids`` and ``poses`` (``T_world_obj``, 4 x 4) of the objects left,
    ``T_world_cam`` (the scene camera, OpenCV axes), ``look_seed`` (the room, table and lights of
    every rebuild of this pile), ``target`` (obj_id of the next target, -1 = none eligible),
    ``rng_seed`` (the next pick's draws), ``failures`` (failed attempts in a row so far)."""

    obj_ids: tuple[int, ...]
    poses: tuple[tuple[float, ...], ...]
    T_world_cam: tuple[float, ...]
    look_seed: int
    target: int
    rng_seed: int
    failures: int = 0

    def pose(self, i: int) -> Pose:
        return Pose.from_matrix(np.asarray(self.poses[i], dtype=np.float64).reshape(4, 4))

    @property
    def camera(self) -> Pose:
        return Pose.from_matrix(np.asarray(self.T_world_cam, dtype=np.float64).reshape(4, 4))

    def to_json(self) -> str:
        return json.dumps({"obj_ids": list(self.obj_ids), "poses": [list(p) for p in self.poses],
                           "T_world_cam": list(self.T_world_cam), "look_seed": self.look_seed,
                           "target": self.target, "rng_seed": self.rng_seed, "failures": self.failures})

    @classmethod
    def from_json(cls, text: str) -> PileState:
        d = json.loads(text)
        return cls(tuple(int(i) for i in d["obj_ids"]), tuple(tuple(float(v) for v in p) for p in d["poses"]),
                   tuple(float(v) for v in d["T_world_cam"]), int(d["look_seed"]), int(d["target"]),
                   int(d["rng_seed"]), int(d.get("failures", 0)))


def flat(T: Pose) -> tuple[float, ...]:
    """A pose as 16 floats (row-major 4 x 4)."""
    return tuple(float(v) for v in T.as_matrix().ravel())
