"""Where the target goes: one of its stable resting poses that admits a grasp of the gripper (its own grasp set).

"Admits a grasp" = at least ``min_grasps`` grasps of the object's set survive
:func:`envs.grasp_sets.rank_grasps` (no approach from below, every gripper box above the table)
with the object resting in that pose, close enough to the centre of mass for the pads to hold
the torque (``max_com_moment``) -- so an object that is wider than the stroke in some
resting pose (a cracker box lying flat) is never asked to be grasped from it. Feasibility does
not depend on the yaw or the x-y position (the table is a horizontal plane), so it is decided
once per stable pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.grasp_sets import GraspSet, RankConfig, rank_grasps
from sim.pose import Pose
from sim.stable_poses import StablePose, stable_poses


@dataclass(frozen=True)
class PlacementConfig:
    """position_jitter: target x-y uniform in +-this [m] around ``centre``; drop_gap: height of
    the lowest point above the table [m]; min_grasps: feasible grasps a pose must admit."""

    position_jitter: float = 0.02
    drop_gap: float = 0.002
    min_grasps: int = 5
    # Hull poses rarer than this (a scissors on its edge, p = 0.011) do not hold in physics; an
    # upright bleach bottle (p = 0.03) does.
    min_probability: float = 0.02
    # Grasps count only if mass x horizontal distance to the centre of mass stays below this
    # [kg m]: a lying bleach bottle (1.1 kg) held by its neck 9 cm off swings down onto the table.
    max_com_moment: float = 0.05


def grasps_within_moment(obj, T_world_obj: Pose, com_obj: np.ndarray, t_world_grasp: np.ndarray,
                         max_com_moment: float) -> int:
    """How many grasps (positions ``t_world_grasp`` (K, 3) [m]) hold the object at ``T_world_obj``
    within the moment bound: mass x horizontal distance to the centre of mass <= ``max_com_moment``
    [kg m]."""
    c = T_world_obj.R @ com_obj + T_world_obj.t
    moment = obj.mass * np.linalg.norm(t_world_grasp[:, :2] - c[:2], axis=1)  # [kg m]
    return int((moment <= max_com_moment).sum())


def admissible_stable_poses(obj, grasp_set: GraspSet, com: np.ndarray,
                            config: PlacementConfig = PlacementConfig(),
                            rank_config: RankConfig = RankConfig(),
                            poses: list[StablePose] | None = None) -> list[StablePose]:
    """Stable poses of ``obj`` that admit >= ``config.min_grasps`` grasps (most probable first).
    ``poses``: its stable poses if already computed (else ``stable_poses(obj, config.min_probability)``)."""
    out = []
    for sp in poses if poses is not None else stable_poses(obj, config.min_probability):
        T = Pose(sp.T_plane_obj.R, sp.T_plane_obj.t + np.array([0.0, 0.0, 0.0]))
        idx, _, t, _ = rank_grasps(grasp_set, T, com, 0.0, rank_config)
        if grasps_within_moment(obj, T, com, t, config.max_com_moment) >= config.min_grasps:
            out.append(sp)
    return out


def yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def sample_placement(poses: list[StablePose], rng: np.random.Generator, table_top_z: float,
                     centre=(0.0, 0.0), config: PlacementConfig = PlacementConfig()) -> tuple[Pose, int]:
    """A seeded ``T_world_obj``: a stable pose drawn with its probability, a uniform yaw, and
    x-y jitter. Returns (pose, index of the stable pose in ``poses``)."""
    p = np.array([s.probability for s in poses])
    i = int(rng.choice(len(poses), p=p / p.sum()))
    Rz = yaw(rng.uniform(0.0, 2 * np.pi))
    xy = np.asarray(centre, dtype=np.float64) + rng.uniform(-config.position_jitter, config.position_jitter, 2)
    T_world_plane = Pose(Rz, np.array([xy[0], xy[1], table_top_z + config.drop_gap]))
    return T_world_plane @ poses[i].T_plane_obj, i
