"""How a grasp world is set up (``envs.world.GraspWorld``'s :class:`WorldConfig`): the scene kind,
the scene and the camera, the objects' preparation, planning, execution, the robot and gripper, the
sensors' noise and the target's motion. Lengths [m], times [s]."""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from typing import Literal

from envs.errors import EnvConfigError
from envs.grasp_execution import GraspExecConfig
from envs.grasp_sets import GraspSetConfig, RankConfig
from envs.motion import TargetMotion
from envs.pile import ClutterConfig
from envs.place_goal import PlaceConfig
from envs.tray import TrayConfig
from envs.placement import PlacementConfig
from envs.robots.gripper import GRIPPER_CHOICES, GRIPPER_MODELS, ROBOT_CHOICES
from sim.camera import ViewpointConfig
from sim.depth_noise import DepthNoiseConfig
from sim.rgb_noise import RgbNoiseConfig
from sim.scene import SceneConfig

SCENE_KINDS = ("single", "clutter")
GRASP_POLICIES = ("replan", "fixed")


@dataclass(frozen=True)
class TaskConfig:
    """What the robot does with the target.

    grasp_policy: ``"replan"`` (the best grasp feasible at the estimated pose) or ``"fixed"`` (the one
        grasp planned from the true resting pose, ``GraspWorld.reference_grasp``, as a grasp database
        would hold it for this object and resting pose, placed at the estimated pose; infeasible
        there: the outcome ``grasp_infeasible``, no other grasp tried).
    place: a successful pick goes on to place the target at a goal pose drawn per scene
        (``envs.place_goal.PlaceConfig``, ``envs.place_execution``; single scenes); None: a pick.
    tray: the goal is inside a tray (``envs.tray.TrayConfig``: the object's footprint plus a clearance
        per side): the place is an insertion, a success when the object rests inside.
    """

    grasp_policy: Literal["replan", "fixed"] = "replan"
    place: PlaceConfig | None = None
    tray: TrayConfig | None = None

    def __post_init__(self) -> None:
        if self.tray is not None and self.place is None:
            raise EnvConfigError("a tray (insert) is where a place puts the target: give place too")
        if self.grasp_policy not in GRASP_POLICIES:
            raise EnvConfigError(f"grasp_policy must be one of {GRASP_POLICIES}, found {self.grasp_policy!r}")  # WorldConfig.scene_kind: the benchmark's words (t6d bench --scene)


@dataclass(frozen=True)
class PandaConfig:
    """Where the Panda stands and how far its reach is checked (``WorldConfig.robot == "panda"``).

    base: (x, y) [m] of its base on the table top, facing +x; the place goals' workspace is measured
        from it for either robot, so both place at the same goals.
    max_reach_checks: ranked grasps tried for reachability before giving up.
    reachable_kept: stop checking after this many reachable grasps.
    """

    base: tuple[float, float] = (-0.55, 0.0)
    max_reach_checks: int = 200
    reachable_kept: int = 5


@dataclass(frozen=True)
class WorldConfig:
    """Scene, placement, planning and execution settings (lengths [m], times [s]).

    scene_kind: ``"single"`` (the default: the target in one of its stable resting poses that
        admit a 2F-85 grasp, distractors dropped around it) or ``"clutter"`` (a pile, :mod:`envs.pile`: ``clutter.n_objects`` objects of the pool dropped
        and settled, the target drawn by the pile's target rule, the grasp planned among the
        neighbours, :mod:`envs.obstacles`; :meth:`GraspWorld.build_pile`); the words are the
        benchmark's (``t6d bench --scene``, ``benchmark.scenarios``). ``placement`` is its old
        name (``"stable"`` for ``"single"``), still read with a ``DeprecationWarning``.
    n_distractors: inclusive range of the number of other objects (``single`` only).
    clutter: piles and planning among neighbours (``envs.pile.ClutterConfig``; ``clutter`` only).
    motion: the target's motion from the first image on (``envs.motion.TargetMotion``: none,
        a belt sliding it, a push; ``single`` only). A ``slide`` scene has the belt under the
        target, which rests ``envs.motion.BELT_THICKNESS`` higher.
    park_height: gripper start height above the table (out of the camera's view).
    robot: ``"2f85"`` (the free-floating gripper, the default) or ``"panda"`` (the Franka Panda
        with the gripper on its flange, standing at ``panda.base`` (x, y) [m] on the table top,
        facing +x, starting from its home posture; grasps it cannot reach are skipped).
    gripper: where the gripper's model comes from: ``"auto"`` (Menagerie's when found, else -- the
        2F-85 only -- the built-in parallel jaw, with a warning), ``"menagerie"`` (or an error) or
        ``"builtin"``; see ``envs.robots.gripper.resolve_gripper``.
    gripper_model: ``"2f85"`` (the Robotiq 2F-85, adaptive) or ``"franka_hand"`` (the Franka Hand, rigid
        parallel fingers, 2 x 40 mm at 70 N each), on either robot; its own grasp sets, width limit
        and wrist-camera mount (``envs.robots.gripper.HAND_MODELS``).
    force_limit: the gripper actuator's force limit [N]; None: the model's own
        (``HandModel.default_force_limit``: the 2F-85's 20 N, the Franka Hand's 2 x 70 N).
    depth_noise: sensor noise added to every depth image the world renders
        (:mod:`sim.depth_noise`; None = the renderer's exact depth). Seeded per scene.
    rgb_noise: colour-sensor noise on every RGB image of the scene camera
        (:mod:`sim.rgb_noise`; None = the renderer's exact image). Seeded per scene.
    task: what the robot does with the target (:class:`TaskConfig`: which grasp, and whether it places).
    prep_cache_size: how many objects' :class:`ObjectPrep` (grasp set, stable poses) a world keeps, least recently used evicted: 32 holds all 21 YCB-Video objects
        (a benchmark never recomputes one) and bounds a world's memory on larger libraries.
    """

    scene: SceneConfig = field(default_factory=lambda: SceneConfig(n_objects=(1, 10)))
    scene_kind: Literal["single", "clutter"] = "single"
    n_distractors: tuple[int, int] = (0, 0)
    distractor_clearance: float = 0.12
    viewpoint: ViewpointConfig = field(default_factory=ViewpointConfig)
    force_limit: float | None = None
    grasp_set: GraspSetConfig = field(default_factory=GraspSetConfig)
    rank: RankConfig = field(default_factory=RankConfig)
    execution: GraspExecConfig = field(default_factory=GraspExecConfig)
    placement_config: PlacementConfig = field(default_factory=PlacementConfig)
    park_height: float = 0.8
    shadows: bool = True
    menagerie_path: str | None = None
    robot: Literal["2f85", "panda"] = "2f85"
    gripper: Literal["auto", "menagerie", "builtin"] = "auto"
    gripper_model: Literal["2f85", "franka_hand"] = "2f85"
    panda: PandaConfig = field(default_factory=lambda: PandaConfig())
    depth_noise: DepthNoiseConfig | None = None
    rgb_noise: RgbNoiseConfig | None = None
    prep_cache_size: int = 32  # objects whose ObjectPrep is kept (least recently used evicted)
    clutter: ClutterConfig = field(default_factory=ClutterConfig)
    motion: TargetMotion = field(default_factory=TargetMotion)
    task: TaskConfig = field(default_factory=lambda: TaskConfig())
    placement: InitVar[str | None] = None

    def __post_init__(self, placement: str | None) -> None:
        if placement is not None:
            import warnings

            warnings.warn("WorldConfig(placement=...) is deprecated: say scene_kind='single' or 'clutter'",
                          DeprecationWarning, stacklevel=3)
            object.__setattr__(self, "scene_kind", {"stable": "single"}.get(placement, placement))
        if self.gripper not in GRIPPER_CHOICES:
            raise EnvConfigError(f"gripper must be one of {GRIPPER_CHOICES}, found {self.gripper!r}")
        if self.gripper_model not in GRIPPER_MODELS:
            raise EnvConfigError(f"gripper_model must be one of {GRIPPER_MODELS}, found {self.gripper_model!r}")
        if self.robot not in ROBOT_CHOICES:
            raise EnvConfigError(f"robot must be one of {ROBOT_CHOICES}, found {self.robot!r}")
        if self.scene_kind not in SCENE_KINDS:
            raise EnvConfigError(f"scene_kind must be one of {SCENE_KINDS}, found {self.scene_kind!r}")
        if self.prep_cache_size < 1:
            raise EnvConfigError(f"prep_cache_size must be >= 1, found {self.prep_cache_size}")
        if self.task.place is not None and (self.scene_kind != "single" or self.motion.moves):
            raise EnvConfigError("a place goal is a still single object's (scene_kind 'single', no motion)")
        if self.motion.moves and self.scene_kind != "single":
            raise EnvConfigError("a moving target is a single-object scene's (scene_kind 'single'), not a pile's")
        lo, hi = self.n_distractors
        if not 0 <= lo <= hi:
            raise EnvConfigError(f"n_distractors must satisfy 0 <= min <= max, found {self.n_distractors}")
