"""Where a placed object should end, and how far from it it ended: the goal of ``--task place``.

The goal is the target's own resting pose turned by a seeded yaw about the vertical and moved
``distance`` over the table in a seeded direction: the same stable pose it started in, so it is
reachable by the object and its height above the table is its start's. It is drawn from the
scene's seed and the truth alone (``place_rng``: a generator of its own, keyed off the scene's,
drawing nothing from it), so it is identical for every estimator, and the scene is the pick's.
Both robots reach it: the rule is the robot's workspace, not the robot of the run (the model
centre within ``workspace`` of the Panda's base whether or not the Panda stands there), and the
object's footprint stays on the table and clear of the distractors.

The final error (:func:`place_errors`) is that of the model centre (the centre of the model's
bounding box, not its frame origin, which the model's authors put anywhere) on the table
[m], the yaw about the vertical [deg] taken modulo the object's rotation symmetry about the
vertical in that resting pose (:func:`sim.stable_poses.rotation_symmetry_order`: the shape's,
since a shape that maps onto itself fills the same place), and the tilt [deg]: the angle
between the object-frame directions that are up at the goal and at the end.

World frame z up, metres; angles in the names' units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.placement import yaw
from sim.pose import Pose
from sim.stable_poses import rotation_symmetry_order

_PLACE_KEY = 0x504C  # "PL": place_rng's spawn key


@dataclass(frozen=True)
class PlaceConfig:
    """The goal's draw and the placing phases (lengths [m], times [s], angles [deg]).

    distance: range of the goal's distance from the start, over the table.
    yaw_deg: range of the goal's turn about the vertical (its sign drawn too).
    workspace: range of the model centre's distance from ``WorldConfig.panda.base`` (either robot).
    table_margin: the footprint's least distance from the table's edge.
    distractor_gap: the footprint's least gap to a distractor's.
    max_draws: goals drawn before the one with the largest gap is taken.
    carry_height: the hand carries the object this high above the goal's grasp.
    carry_time, lower_time: the carry over the goal, and the fast part of the descent down to
        ``lower_clearance`` above where the robot believes the object touches; ``hover_time``: the
        wait there before the slow descent, while the load's swing dies down.
    place_speed: [m/s] the slow descent from there, until contact is sensed or
        ``max_overtravel`` below the believed contact (the commanded height's stop).
    contact_threshold, contact_force, contact_window: contact is sensed when what the robot itself
        senses of a push from below (``GripperHandles.contact_signal``) grew over the last
        ``contact_window`` [s] of the slow descent by ``contact_threshold`` [m] of the floating
        mount's upward lag behind its command (the weld's spring) or by ``contact_force`` [N] of the
        Panda's joint-torque estimate of the upward force at its hand (a few N of noise before
        contact, 20-70 N after); never from the object's contacts.
    release_time, retreat, retreat_time, settle_time: open the fingers, back off along the
        approach axis, wait with the hand away before measuring.
    drop_height: the object's lowest point higher than this above the table at the release is
        ``dropped``.
    topple_deg: a final tilt above this is ``toppled`` (not in the goal's stable pose).
    symmetry_tol: [m] a rotation about the vertical maps the model onto itself within this (at least).
    tolerances: the (mm, deg) pairs every record states success at; ``headline``: the reward's.
    """

    distance: tuple[float, float] = (0.15, 0.25)
    yaw_deg: tuple[float, float] = (15.0, 90.0)
    workspace: tuple[float, float] = (0.30, 0.75)
    table_margin: float = 0.04
    distractor_gap: float = 0.03
    max_draws: int = 64
    carry_height: float = 0.15
    carry_time: float = 1.5
    lower_time: float = 1.0
    hover_time: float = 1.0
    lower_clearance: float = 0.03
    place_speed: float = 0.03
    max_overtravel: float = 0.03
    contact_threshold: float = 0.004
    contact_force: float = 10.0
    contact_window: float = 0.2
    release_time: float = 0.5
    retreat: float = 0.10
    retreat_time: float = 1.0
    settle_time: float = 1.0
    drop_height: float = 0.01
    topple_deg: float = 20.0
    symmetry_tol: float = 0.004
    tolerances: tuple[tuple[float, float], ...] = ((5.0, 5.0), (10.0, 10.0), (20.0, 20.0))
    headline: tuple[float, float] = (10.0, 10.0)


@dataclass(frozen=True)
class PlaceGoal:
    """``T_world_obj`` where the object should rest; its ``distance`` [m] and ``yaw_deg`` from the
    start; the model's ``centre`` in the object frame [m]; ``symmetry_order`` about the vertical
    in this resting pose (0: any turn, 1: none)."""

    T_world_obj: Pose
    distance: float
    yaw_deg: float
    centre: np.ndarray
    symmetry_order: int


@dataclass(frozen=True)
class PlaceErrors:
    """The final pose against the goal: the model centre's distance on the table [m], the yaw
    modulo the symmetry and the tilt [deg], and the height of the centre above the goal's [m]."""

    position: float
    yaw_deg: float
    tilt_deg: float
    height: float

    def within(self, mm: float, deg: float) -> bool:
        return bool(self.position * 1000.0 <= mm and self.yaw_deg <= deg and self.tilt_deg <= deg)


def place_rng(scene_rng: np.random.Generator) -> np.random.Generator:
    """The goal's own generator for a scene built from ``scene_rng`` (keyed off its seed sequence,
    neither drawing from it nor spawning a child of it)."""
    ss = scene_rng.bit_generator.seed_seq
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, _PLACE_KEY)))


def model_centre(points: np.ndarray) -> np.ndarray:
    """(3,) the centre of the model's bounding box in its frame [m]."""
    return 0.5 * (points.min(0) + points.max(0))


def footprint_radius(points_world: np.ndarray, centre_xy: np.ndarray) -> float:
    """[m] the largest horizontal distance of the points (N, 3) [m] from ``centre_xy``."""
    return float(np.linalg.norm(points_world[:, :2] - centre_xy, axis=1).max())


def draw_place_goal(rng: np.random.Generator, T_rest: Pose, obj, config: PlaceConfig,
                    table_half_size: tuple[float, float], robot_base_xy, distractors: list[tuple[np.ndarray, float]]
                    ) -> PlaceGoal:
    """The goal of ``obj`` (``sim.object_model.ObjectModel``) resting at ``T_rest``: see the module
    docstring. ``distractors``: (centre xy [m], footprint radius [m]) of the other objects. Draws
    up to ``max_draws`` (distance, direction, yaw) and keeps the first that meets every rule, else
    the one with the largest margin (deterministic: a function of the seed and the truth). The
    symmetry's tolerance is ``symmetry_tol`` or 3 % of the diameter, the larger (a scanned box
    turned half round fills its place within ~6 mm)."""
    points = obj.points
    centre = model_centre(points)
    up_obj = T_rest.R.T @ np.array([0.0, 0.0, 1.0])
    order = rotation_symmetry_order(obj.mesh, up_obj, centre, tol=max(config.symmetry_tol, 0.03 * obj.diameter))
    c_rest = T_rest.R @ centre + T_rest.t
    base = np.asarray(robot_base_xy, dtype=np.float64)
    half = np.asarray(table_half_size, dtype=np.float64)
    best, best_margin = None, -np.inf
    for _ in range(config.max_draws):
        d = rng.uniform(*config.distance)
        phi = rng.uniform(0.0, 2 * np.pi)
        psi = np.deg2rad(rng.uniform(*config.yaw_deg) * rng.choice([-1.0, 1.0]))
        Rz = yaw(psi)
        c_goal = c_rest + np.array([d * np.cos(phi), d * np.sin(phi), 0.0])
        R_goal = Rz @ T_rest.R
        T_goal = Pose(R_goal, c_goal - R_goal @ centre)
        pts = points @ R_goal.T + T_goal.t
        radius = footprint_radius(pts, c_goal[:2])
        margins = [float((half - np.abs(pts[:, :2])).min()) - config.table_margin]
        reach = float(np.linalg.norm(c_goal[:2] - base))
        margins.append(min(reach - config.workspace[0], config.workspace[1] - reach))
        margins += [float(np.linalg.norm(c_goal[:2] - xy)) - radius - r - config.distractor_gap for xy, r in distractors]
        margin = min(margins)
        if margin > best_margin:
            best, best_margin = (T_goal, d, float(np.rad2deg(psi))), margin
        if margin >= 0:
            break
    T_goal, d, psi_deg = best
    return PlaceGoal(T_goal, float(d), psi_deg, centre, order)


def place_errors(T_final: Pose, goal: PlaceGoal) -> PlaceErrors:
    """The final pose's errors against ``goal`` (see the module docstring)."""
    from scipy.spatial.transform import Rotation

    c = goal.centre
    d = (T_final.R @ c + T_final.t) - (goal.T_world_obj.R @ c + goal.T_world_obj.t)
    up = np.array([0.0, 0.0, 1.0])
    up_goal, up_final = goal.T_world_obj.R.T @ up, T_final.R.T @ up
    tilt = float(np.degrees(np.arccos(np.clip(up_goal @ up_final, -1.0, 1.0))))
    # the twist of the relative rotation about the world's vertical (swing-twist decomposition)
    x, y, z, w = Rotation.from_matrix(T_final.R @ goal.T_world_obj.R.T).as_quat()
    twist = float(np.degrees(2.0 * np.arctan2(z, w)))
    return PlaceErrors(float(np.linalg.norm(d[:2])), yaw_modulo(twist, goal.symmetry_order), tilt, float(d[2]))


def yaw_modulo(yaw_deg: float, order: int) -> float:
    """|yaw| [deg] modulo a rotation symmetry of ``order`` (0: any turn -> 0; 1: none), in [0, 180 / order]."""
    if order == 0:
        return 0.0
    period = 360.0 / max(order, 1)
    r = yaw_deg % period
    return float(min(r, period - r))
