"""A sim/ scene with the robot (the floating gripper, or the Panda carrying it) and a viewer
camera added before compilation. The gripper is Menagerie's 2F-85 or the built-in parallel
jaw, or the Franka Hand (:func:`envs.robots.gripper.resolve_gripper`).

``sim.scene.scene_spec`` gives the uncompiled scene; this module adds the viewer camera and the
gripper and compiles it with ``sim.scene.compile_scene``; the result is an ordinary
:class:`sim.scene.Scene`, rendered by :class:`sim.render.SceneRenderer` (the gripper's visual geoms are group 2 like the objects',
so it appears in the images; its ``geom_instance`` is -1).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from envs.robots.gripper import GripperModel, add_floating_gripper, resolve_gripper
from envs.robots.panda import ARM_JOINTS, HOME, PandaIK, add_panda, add_panda_carrying
from sim.camera import YCBV_INTRINSICS, Intrinsics
from sim.errors import SceneError
from sim.objects import ObjectLibrary
from sim.pose import Pose
from sim.scene import Scene, SceneConfig, scene_spec
from sim.scene import compile_scene as sim_compile_scene

VIEWER_CAMERA = "viewer"


def assemble_spec(library: ObjectLibrary, rng: np.random.Generator, config: SceneConfig,
                  obj_ids: Sequence[int], poses: Sequence[Pose], intrinsics: Intrinsics = YCBV_INTRINSICS):
    """The uncompiled ``MjSpec``: ``sim.scene.scene_spec`` (table, lights, objects at ``T_world_obj``,
    the scene camera ``cam``) plus a free ``viewer`` camera. ``rng`` draws lights and table look
    exactly as ``sim.scene.build_scene`` does."""
    objects = tuple(library.by_id(i) for i in obj_ids)
    if len(poses) != len(objects):
        raise SceneError(f"expected {len(objects)} poses, found {len(poses)}")
    spec = scene_spec(objects, poses, rng, config, intrinsics)
    spec.modelname = "t6d_grasp_scene"
    spec.worldbody.add_camera(name=VIEWER_CAMERA, pos=[0.9, -0.9, config.table_top_z + 0.7],
                              xyaxes=[0.707, 0.707, 0, -0.35, 0.35, 0.87], fovy=45.0)
    return spec


def compile_scene(spec, library: ObjectLibrary, config: SceneConfig, obj_ids: Sequence[int],
                  intrinsics: Intrinsics = YCBV_INTRINSICS) -> Scene:
    """Compile ``spec`` into a :class:`sim.scene.Scene` (objects ``obj{k}`` in ``obj_ids`` order)."""
    return sim_compile_scene(spec, [library.by_id(i) for i in obj_ids], config, intrinsics)


def build_grasp_scene(library: ObjectLibrary, rng: np.random.Generator, config: SceneConfig,
                      obj_ids: Sequence[int], poses: Sequence[Pose], T_world_gripper: Pose,
                      intrinsics: Intrinsics = YCBV_INTRINSICS, menagerie_path: str | os.PathLike | None = None,
                      force_limit: float | None = None, robot: str = "2f85",
                      T_world_robot_base: Pose | None = None, gripper: GripperModel | None = None,
                      extra=None) -> Scene:
    """:func:`assemble_spec` + the robot, compiled. ``robot="2f85"``: the floating gripper with its
    base at ``T_world_gripper``; ``"panda"``: the Panda at ``T_world_robot_base`` with the
    gripper on its flange (``T_world_gripper`` unused; the arm starts at its home posture).
    ``gripper``: which model (None: ``resolve_gripper("auto", menagerie_path)``); ``extra``: called
    with the uncompiled spec after the robot is added (e.g. ``envs.motion.add_belt``)."""
    if gripper is None:
        gripper = resolve_gripper("auto", menagerie_path)
    spec = assemble_spec(library, rng, config, obj_ids, poses, intrinsics)
    # The Menagerie models' mesh paths are relative to their own folders: attach resolves them.
    if robot == "2f85":
        add_floating_gripper(spec, T_world_gripper, gripper, force_limit=force_limit)
    elif robot == "panda":
        add_panda_carrying(spec, T_world_robot_base, menagerie_path, force_limit=force_limit, gripper=gripper)
    else:
        raise SceneError(f"robot must be '2f85' or 'panda', found {robot!r}")
    if extra is not None:
        extra(spec)
    return compile_scene(spec, library, config, obj_ids, intrinsics)


def build_panda_scene(library, rng, config, obj_ids, poses, T_world_base: Pose | None = None,
                      menagerie_path=None):
    """A ``sim.scene.Scene`` with the Panda at the table's edge (default: 0.55 m behind the
    centre, facing +x) instead of the floating gripper."""
    import mujoco

    spec = assemble_spec(library, rng, config, obj_ids, poses)
    if T_world_base is None:
        T_world_base = Pose(np.eye(3), [-0.55, 0.0, config.table_top_z])
    # Menagerie's panda.xml uses implicitfast (its stiff PD servos); attach keeps the parent's
    # option, so set it first (no attach conflict).
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    add_panda(spec, T_world_base, menagerie_path)
    scene = compile_scene(spec, library, config, obj_ids)
    qadr = [scene.model.jnt_qposadr[mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS]
    scene.data.qpos[qadr] = HOME
    ik = PandaIK(scene.model)
    ik.command(scene.data, HOME)
    mujoco.mj_forward(scene.model, scene.data)
    return scene, ik
