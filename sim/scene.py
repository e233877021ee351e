"""Programmatic MuJoCo scenes (``MjSpec``): room, table, exposed lights, camera and 1-10 YCB
objects dropped in random non-penetrating poses, then settled by physics until still.

World frame: z up, metres, the table top is the plane ``z = config.table_top_z`` centred on
the z axis. Object bodies are in the YCB-Video model frame (a mesh geom with default pos/quat
makes the body frame the model frame; MuJoCo's internal re-centring is compensated).
Visual geoms are in group 2 (no contacts), collision geoms in group 3 (never drawn), as in
MuJoCo Menagerie. Everything random comes from the ``numpy.random.Generator`` passed in.
Quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from sim.camera import YCBV_INTRINSICS, Intrinsics, configure_mujoco_camera, mujoco_camera_pose, opencv_camera_pose
from sim.collision import CollisionSettings, part_volume
from sim.errors import SceneError
from sim.exposure import EXPOSURE_NUMERIC
from sim.object_model import ObjectModel
from sim.objects import ObjectLibrary
from sim.pose import Pose
from sim.textures import FLOOR_KINDS, TABLE_KINDS, floor_texture, table_texture, wall_texture

log = logging.getLogger(__name__)

CAMERA_NAME = "cam"
VISUAL_GROUP = 2
COLLISION_GROUP = 3

# Lighting before exposure (sim.scene._add_environment scales all of it by one gain): the
# headlight (at the camera) and each light's specular colour; MuJoCo's default material
# specular (0.5) is the most any material here has, which bounds a highlight.
HEADLIGHT_AMBIENT = np.full(3, 0.25)
HEADLIGHT_DIFFUSE = np.full(3, 0.3)
LIGHT_SPECULAR = 0.2
MAX_MATERIAL_SPECULAR = 0.5


@dataclass(frozen=True)
class SceneConfig:
    """Scene layout, physics and domain-randomisation settings (lengths [m], times [s]).

    n_objects: inclusive range of the object count, sampled without replacement.
    object_friction: MuJoCo (sliding, torsional, rolling); grasps held with these in a probe.
    condim: 6 adds rolling friction -- with the default 3, round objects kept rolling > 10 s
        simulated; with 6 a 10-object drop settled in ~1.2 s simulated.
    settle_*: settling ends when no point of any object on the table moves faster than
        ``settle_speed`` [m/s] (bound: |v| + |w| r, r the farthest vertex) for ``settle_hold``
        [s], or after ``max_settle_time`` [s]. (An angular-velocity bound alone never ended:
        a resting marker rocks at ~0.1 rad/s while its centre stays put to 0.1 mm.)
    settle_rolling_friction: rolling friction [m] used only while settling: with the task's
        0.0001 a can rolling at 0.2 m/s needs ~10 s to stop (deceleration g * 0.0001 / r);
        with 0.01, 8 of 8 stand-in drops of 10 objects settled in 0.9-2.2 s.
    light_count, light_colour, table_texture_prob: domain-randomisation ranges.
    exposure: range of the exposure, drawn per scene: every light, the headlight included, is
        scaled so that a white surface lit head-on by all of them at once (and a highlight of
        the shiniest material) reaches this share of full scale -- as a camera's auto-exposure
        keeps a white surface below saturation. MuJoCo's lighting is linear (measured: a
        headlight of ambient 0.25 + diffuse 0.3 on a white face renders 140 = 0.55 x 255).
    exposure_target: range of the mean image brightness [0-255] the camera's auto-exposure
        aims at, drawn per scene (``sim.exposure``: a gain after rendering, held back so the
        brightest 0.5 % of pixels stay at most 245).
    room: walls around the table (floor, walls and table with procedural textures,
        ``sim.textures``); off: the floor only (plain concrete), the table in a void.
    room_half_size: range of the room's half extents in x and y [m], beyond every viewpoint
        (``sim.camera.ViewpointConfig``: at most ~1.3 m from the table centre) and light;
        room_height: its walls' height [m].
    shadow_lights: how many of the lights cast shadows (each costs a shadow-map pass: 3
        shadow-casting lights rendered at 1.4 fps, 1 at 4.6 fps, 640x480 llvmpipe, shared CPU).
    """

    n_objects: tuple[int, int] = (1, 10)
    table_top_z: float = 0.4
    table_half_size: tuple[float, float] = (0.45, 0.35)
    table_thickness: float = 0.03
    drop_half_extent: float = 0.2
    drop_clearance: float = 0.01
    timestep: float = 0.002
    object_friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: int = 6
    impratio: float = 10.0
    max_settle_time: float = 5.0
    settle_speed: float = 0.01
    settle_rolling_friction: float = 0.01
    settle_hold: float = 0.1
    light_count: tuple[int, int] = (1, 3)
    light_colour: tuple[float, float] = (0.5, 1.0)
    table_texture_prob: float = 0.5
    exposure: tuple[float, float] = (0.8, 0.95)
    exposure_target: tuple[float, float] = (100.0, 140.0)
    room: bool = True
    room_half_size: tuple[float, float] = (1.8, 3.0)
    room_height: float = 2.8
    shadow_lights: int = 1
    collision: CollisionSettings = field(default_factory=CollisionSettings)

    def __post_init__(self) -> None:
        lo, hi = self.n_objects
        if not 1 <= lo <= hi:
            raise SceneError(f"n_objects must satisfy 1 <= min <= max, found {self.n_objects}")


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :meth:`Scene.settle`: whether all objects came to rest, the simulated time
    it took [s], and the obj_ids of objects that never settled or fell off the table."""

    settled: bool
    time: float
    unsettled: tuple[int, ...] = ()
    fell_off: tuple[int, ...] = ()


@dataclass(eq=False)
class Scene:
    """A compiled scene. ``objects[k]`` is instance ``k``; its body id is ``body_ids[k]``;
    ``geom_instance[g]`` is the instance of geom ``g`` or -1 (table, floor)."""

    model: object
    data: object
    objects: tuple[ObjectModel, ...]
    body_ids: tuple[int, ...]
    geom_instance: np.ndarray
    config: SceneConfig
    intrinsics: Intrinsics
    settle_result: SettleResult | None = None

    @property
    def obj_ids(self) -> list[int]:
        return [o.obj_id for o in self.objects]

    @property
    def camera_id(self) -> int:
        import mujoco

        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)

    def T_world_obj(self, k: int) -> Pose:
        """Pose of instance ``k`` (its model frame) in the world."""
        b = self.body_ids[k]
        return Pose(self.data.xmat[b].reshape(3, 3).copy(), self.data.xpos[b].copy())  # not views of the live state

    @property
    def T_world_cam(self) -> Pose:
        """The scene camera, OpenCV convention."""
        c = self.camera_id
        return opencv_camera_pose(self.data.cam_xpos[c], self.data.cam_xmat[c])

    def set_camera(self, T_world_cam: Pose) -> None:
        """Move the scene camera to the OpenCV pose ``T_world_cam`` (no recompilation)."""
        import mujoco

        c = self.camera_id
        self.model.cam_pos[c], self.model.cam_quat[c] = mujoco_camera_pose(T_world_cam)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    @contextmanager
    def viewed_from(self, T_world_cam: Pose, intrinsics: Intrinsics) -> Iterator[None]:
        """Within the ``with`` block the scene camera is another camera: at the OpenCV pose
        ``T_world_cam`` with ``intrinsics`` (any image size; a renderer of that size draws it,
        ``sim.render.SceneRenderer``), e.g. a camera on the robot's wrist. Pose, intrinsics and
        ``self.intrinsics`` are restored exactly on exit; physics is untouched (only the camera
        and lights' kinematics are recomputed)."""
        import mujoco

        now = self.intrinsics
        c, m = self.camera_id, self.model
        saved = m.cam_pos[c].copy(), m.cam_quat[c].copy(), m.cam_intrinsic[c].copy()
        # MuJoCo's frustum is the sensor's: a render of another size samples it at that size's pitch
        pitch = m.cam_sensorsize[c] / np.array([intrinsics.width, intrinsics.height])  # [m/px]
        # configure_mujoco_camera's layout: focal lengths, then the principal point's offset
        m.cam_intrinsic[c] = [intrinsics.fx * pitch[0], intrinsics.fy * pitch[1],
                              (intrinsics.width / 2 - (intrinsics.cx + 0.5)) * pitch[0],
                              (intrinsics.height / 2 - (intrinsics.cy + 0.5)) * pitch[1]]
        self.intrinsics = intrinsics
        try:
            self.set_camera(T_world_cam)
            yield
        finally:
            m.cam_pos[c], m.cam_quat[c], m.cam_intrinsic[c] = saved
            self.intrinsics = now
            mujoco.mj_kinematics(m, self.data)
            mujoco.mj_camlight(m, self.data)

    def clutter_centre(self) -> np.ndarray:
        """Mean position [m] of the objects still on the table (the table centre if none)."""
        on = [self.data.xpos[b] for b, o in zip(self.body_ids, self.objects)
              if self.settle_result is None or o.obj_id not in self.settle_result.fell_off]
        if not on:
            return np.array([0.0, 0.0, self.config.table_top_z])
        return np.mean(on, axis=0)

    def settle(self) -> SettleResult:
        """Step physics until every object is still (velocity criterion) or time runs out."""
        import mujoco

        cfg, m, d = self.config, self.model, self.data
        dofs = [m.jnt_dofadr[m.body_jntadr[b]] for b in self.body_ids]
        chunk = max(1, int(round(0.01 / m.opt.timestep)))  # check every 10 ms
        # farthest vertex from the body origin [m]: bounds the speed of any point with |v| + |w| r
        radii = [float(np.linalg.norm(o.mesh.vertices, axis=1).max()) for o in self.objects]
        # Settle with more rolling friction (round objects stop), then restore the task's value.
        obj_geoms = np.flatnonzero(self.geom_instance >= 0)
        rolling = m.geom_friction[obj_geoms, 2].copy()
        m.geom_friction[obj_geoms, 2] = np.maximum(rolling, cfg.settle_rolling_friction)
        still_for = 0.0
        moving: list[int] = []
        while d.time < cfg.max_settle_time:
            mujoco.mj_step(m, d, nstep=chunk)
            # Objects that fell to the floor are reported, not waited for.
            moving = [k for k, a in enumerate(dofs)
                      if d.xpos[self.body_ids[k]][2] > cfg.table_top_z - 0.02
                      and np.linalg.norm(d.qvel[a:a + 3]) + radii[k] * np.linalg.norm(d.qvel[a + 3:a + 6])
                      > cfg.settle_speed]
            still_for = 0.0 if moving else still_for + chunk * m.opt.timestep
            if still_for >= cfg.settle_hold:
                break
        m.geom_friction[obj_geoms, 2] = rolling
        on = over_table(d.xpos[list(self.body_ids)], cfg.table_half_size, cfg.table_top_z)
        fell = tuple(o.obj_id for o, ok in zip(self.objects, on) if not ok)
        result = SettleResult(settled=still_for >= cfg.settle_hold, time=float(d.time),
                              unsettled=tuple(self.objects[k].obj_id for k in moving), fell_off=fell)
        if moving or fell:
            log.warning("settling: %s", result)
        self.settle_result = result
        return result


def over_table(points: np.ndarray, table_half_size: tuple[float, float], table_top_z: float) -> np.ndarray:
    """(N,) bool: which points [m] (body positions) are over the table top -- centred on the z
    axis, half sizes ``table_half_size`` -- and not more than 2 cm below its top (an object below
    that has fallen to the floor)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    hx, hy = table_half_size
    return (p[:, 2] >= table_top_z - 0.02) & (np.abs(p[:, 0]) <= hx) & (np.abs(p[:, 1]) <= hy)


def choose_objects(library: ObjectLibrary, rng: np.random.Generator, n_objects: tuple[int, int]) -> list[int]:
    """obj_ids of a random subset (without replacement) of size in ``n_objects`` (inclusive)."""
    lo, hi = n_objects
    hi = min(hi, len(library))
    if lo > hi:
        raise SceneError(f"asked for at least {lo} objects, the library has {len(library)}")
    n = int(rng.integers(lo, hi + 1))
    return [int(i) for i in rng.choice(library.obj_ids, size=n, replace=False)]


def build_scene(library: ObjectLibrary, rng: np.random.Generator, config: SceneConfig | None = None,
                obj_ids: Sequence[int] | None = None, intrinsics: Intrinsics = YCBV_INTRINSICS,
                poses: Sequence[Pose] | None = None) -> Scene:
    """Build and compile a scene (not yet settled; call ``scene.settle()``).

    Args:
        library: where the objects come from.
        rng: the only source of randomness (object subset, drop poses, lights, table look).
        obj_ids: objects to place (default: a random subset of ``config.n_objects``).
        intrinsics: camera intrinsics and render size.
        poses: optional ``T_world_obj`` per object instead of random drop poses (tests).
    """

    config = config or SceneConfig()
    if obj_ids is None:
        obj_ids = choose_objects(library, rng, config.n_objects)
    if len(set(obj_ids)) != len(obj_ids) or not obj_ids:
        raise SceneError(f"obj_ids must be non-empty and distinct, found {list(obj_ids)}")
    objects = tuple(library.by_id(i) for i in obj_ids)
    if poses is None:
        poses = drop_poses(objects, rng, config)
    elif len(poses) != len(objects):
        raise SceneError(f"expected {len(objects)} poses, found {len(poses)}")

    return compile_scene(scene_spec(objects, poses, rng, config, intrinsics), objects, config, intrinsics)


def scene_spec(objects: Sequence[ObjectModel], poses: Sequence[Pose], rng: np.random.Generator,
               config: SceneConfig, intrinsics: Intrinsics = YCBV_INTRINSICS):
    """The uncompiled ``MjSpec``: floor, table, lights (drawn from ``rng``), the scene camera
    ``cam`` with ``intrinsics``, and body ``obj{k}`` at ``poses[k]`` (``T_world_obj``) for each
    object. Callers may add bodies (a gripper) before ``compile_scene``."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = "t6d_scene"
    spec.compiler.degree = False
    spec.compiler.inertiagrouprange = [COLLISION_GROUP, COLLISION_GROUP]  # mass from collision parts
    spec.option.timestep = config.timestep
    # Elliptic friction cones with impratio 10 (as Menagerie's 2F-85 scene, for non-slip
    # grasps): 12 of 12 ten-object YCB drops settled in 1.1-2.5 s simulated, against 10 of 12
    # (1.3-5 s, slow creep in stacks) with MuJoCo's default pyramidal cones and impratio 1.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = config.impratio
    spec.stat.extent = 1.0  # znear/zfar below are fractions of this: 2 cm .. 10 m
    spec.stat.center = [0.0, 0.0, config.table_top_z]
    spec.visual.map.znear = 0.02
    spec.visual.map.zfar = 10.0
    spec.visual.quality.shadowsize = 2048
    spec.visual.global_.offwidth = max(intrinsics.width, 640)
    spec.visual.global_.offheight = max(intrinsics.height, 480)
    _add_environment(spec, rng, config)
    cam = spec.worldbody.add_camera(name=CAMERA_NAME)
    configure_mujoco_camera(cam, intrinsics)
    cam.pos = [0.0, -1.0, config.table_top_z + 0.6]

    for k, (obj, T_world_obj) in enumerate(zip(objects, poses)):
        _add_object(spec, k, obj, T_world_obj, config)
    return spec


def compile_scene(spec, objects: Sequence[ObjectModel], config: SceneConfig,
                  intrinsics: Intrinsics = YCBV_INTRINSICS) -> Scene:
    """Compile a ``scene_spec`` (possibly with more bodies) into a :class:`Scene`."""
    import mujoco

    objects = tuple(objects)
    try:
        model = spec.compile()
    except Exception as e:
        raise SceneError(f"MuJoCo could not compile the scene with {[o.name for o in objects]}: {e}") from e
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body_ids = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj{k}") for k in range(len(objects)))
    body_to_instance = -np.ones(model.nbody, dtype=np.int32)
    body_to_instance[list(body_ids)] = np.arange(len(objects))
    return Scene(model, data, objects, body_ids, body_to_instance[model.geom_bodyid], config, intrinsics)


def _add_environment(spec, rng: np.random.Generator, config: SceneConfig) -> None:
    """Room (floor, walls), table (top at ``table_top_z``) and randomised lights, exposed.

    The scene's stream ``rng`` draws exactly what it always drew here (table colours, whether
    the top is textured, the lights), so the viewpoint and everything drawn after keep their
    values; the look added since (texture kinds and patterns, the room, the exposure) comes
    from a child generator (``rng.spawn``, which does not advance ``rng``).
    """
    import mujoco

    look = rng.spawn(1)[0]
    wb = spec.worldbody
    hx, hy = config.table_half_size
    th = config.table_thickness
    top = config.table_top_z

    # The table: the stream's draws as before, their meaning now a procedural top.
    table_rgb = rng.uniform(0.2, 0.9, 3)
    textured = rng.random() < config.table_texture_prob
    if textured:
        second_rgb = rng.uniform(0.1, 0.9, 3)
        repeat = float(rng.integers(2, 12))
        kind = str(look.choice([k for k in TABLE_KINDS if k != "plain"]))
    else:
        second_rgb, repeat, kind = table_rgb, 1.0, "plain"
    image = table_texture(kind, look, table_rgb, second_rgb)
    # tiles per metre: wood grain and stone over tens of centimetres, a weave a few cm (both
    # uniforms are drawn whatever the kind: the look's stream, and so every image, depends on it)
    per_metre = {"wood": look.uniform(1.0, 2.5), "stone": look.uniform(1.0, 3.0),
                 "fabric": repeat, "plain": 1.0}[kind]
    _add_textured_material(spec, "table", image, per_metre, specular=look.uniform(0.05, 0.3))
    # The floor objects falling off the table land on (first: the geoms keep their order).
    floor_kind = str(look.choice(FLOOR_KINDS)) if config.room else "concrete"
    _add_textured_material(spec, "floor", floor_texture(floor_kind, look, size=128), look.uniform(0.8, 2.0),
                           specular=look.uniform(0.05, 0.2))
    wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.1], material="floor_mat")
    wb.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, th / 2],
                pos=[0.0, 0.0, top - th / 2], material="table_mat", friction=[1.0, 0.005, 0.0001])
    leg_h = (top - th) / 2
    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        wb.add_geom(name=f"table_leg{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.02, 0.02, leg_h],
                    pos=[sx * (hx - 0.04), sy * (hy - 0.04), leg_h], rgba=[0.3, 0.3, 0.3, 1.0])

    # The room: walls (visual only) beyond every viewpoint and light.
    if config.room:
        rx, ry = look.uniform(*config.room_half_size, 2)
        wall_h = config.room_height
        _add_textured_material(spec, "wall", wall_texture(look, size=128), 1.0, specular=0.05)
        for name, pos, size in (("wall_n", [0.0, ry, wall_h / 2], [rx, 0.02, wall_h / 2]),
                                ("wall_s", [0.0, -ry, wall_h / 2], [rx, 0.02, wall_h / 2]),
                                ("wall_e", [rx, 0.0, wall_h / 2], [0.02, ry, wall_h / 2]),
                                ("wall_w", [-rx, 0.0, wall_h / 2], [0.02, ry, wall_h / 2])):
            wb.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, material="wall_mat",
                        contype=0, conaffinity=0)

    # Lights drawn as before, then exposed: every light (the headlight too) scaled so that a
    # white surface facing all of them at once reaches ``exposure`` of full scale.
    lo, hi = config.light_count
    lights = []
    for i in range(int(rng.integers(lo, hi + 1))):
        az, r, z = rng.uniform(0, 2 * np.pi), rng.uniform(0.3, 1.5), top + rng.uniform(1.0, 2.0)
        pos = np.array([r * np.cos(az), r * np.sin(az), z])
        colour = rng.uniform(*config.light_colour, 3) * rng.uniform(0.6, 1.0)
        lights.append((pos, colour))
    specular = np.full(3, LIGHT_SPECULAR)
    worst = HEADLIGHT_AMBIENT + HEADLIGHT_DIFFUSE + sum(c + MAX_MATERIAL_SPECULAR * specular for _, c in lights)
    gain = look.uniform(*config.exposure) / float(np.max(worst))
    spec.visual.headlight.ambient = list(gain * HEADLIGHT_AMBIENT)
    spec.visual.headlight.diffuse = list(gain * HEADLIGHT_DIFFUSE)
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.add_numeric(name=EXPOSURE_NUMERIC, data=[look.uniform(*config.exposure_target)])
    for i, (pos, colour) in enumerate(lights):
        direction = np.array([0.0, 0.0, top]) - pos
        wb.add_light(name=f"light{i}", pos=pos, dir=direction / np.linalg.norm(direction),
                     diffuse=gain * colour, specular=gain * specular, castshadow=i < config.shadow_lights)


def _add_textured_material(spec, name: str, image: np.ndarray, per_metre: float, specular: float) -> None:
    """Material ``{name}_mat`` showing the (N, N, 3) uint8 ``image`` as a 2D texture repeated
    ``per_metre`` times per metre of surface."""
    import mujoco

    h, w, _ = image.shape
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=w, height=h, nchannel=3)
    tex.data = np.ascontiguousarray(image, dtype=np.uint8).tobytes()
    mat = spec.add_material(name=f"{name}_mat", texuniform=True, texrepeat=[per_metre, per_metre],
                            specular=specular, shininess=0.3)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name


def _add_object(spec, k: int, obj: ObjectModel, T_world_obj: Pose, config: SceneConfig) -> None:
    """Body ``obj{k}`` with a free joint, one visual geom and its convex collision parts."""
    import mujoco

    from sim.camera import mat_to_quat_wxyz

    body = spec.worldbody.add_body(name=f"obj{k}", pos=T_world_obj.t, quat=mat_to_quat_wxyz(T_world_obj.R))
    body.add_freejoint(name=f"obj{k}_joint")
    contact = dict(friction=list(config.object_friction), condim=config.condim)
    if obj.primitive is not None:  # stand-in: exact primitive, visual and collision
        kind, *size = obj.primitive
        if kind == "box":
            gtype, gsize, volume = mujoco.mjtGeom.mjGEOM_BOX, [s / 2 for s in size], float(np.prod(size))
        else:
            gtype, gsize, volume = mujoco.mjtGeom.mjGEOM_CYLINDER, [size[0], size[1] / 2, 0], np.pi * size[0] ** 2 * size[1]
        body.add_geom(name=f"obj{k}_visual", type=gtype, size=gsize, rgba=list(obj.rgba),
                      contype=0, conaffinity=0, group=VISUAL_GROUP)
        body.add_geom(name=f"obj{k}_col0", type=gtype, size=gsize, rgba=[0, 0, 0, 0],
                      group=COLLISION_GROUP, density=obj.mass / volume, **contact)
        return

    mesh_name = f"obj{k}_mesh"
    if obj.mesh_path is not None and obj.mesh_path.suffix.lower() == ".obj":
        spec.add_mesh(name=mesh_name, file=str(obj.mesh_path.resolve()))
    else:
        spec.add_mesh(name=mesh_name, uservert=np.asarray(obj.mesh.vertices, dtype=np.float32).ravel(),
                      userface=np.asarray(obj.mesh.faces, dtype=np.int32).ravel())
    visual = dict(rgba=list(obj.rgba))
    if obj.texture_path is not None:
        tex = spec.add_texture(name=f"obj{k}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               file=str(obj.texture_path.resolve()))
        mat = spec.add_material(name=f"obj{k}_mat", specular=0.2, shininess=0.2)
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
        visual = dict(material=mat.name)
    body.add_geom(name=f"obj{k}_visual", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name,
                  contype=0, conaffinity=0, group=VISUAL_GROUP, **visual)

    parts = obj.collision_parts(config.collision)
    density = obj.mass / sum(part_volume(p) for p in parts)  # [kg/m^3]; mesh volumes are unreliable
    for i, (v, f) in enumerate(parts):
        name = f"obj{k}_col{i}_mesh"
        spec.add_mesh(name=name, uservert=np.asarray(v, dtype=np.float32).ravel(),
                      userface=np.asarray(f, dtype=np.int32).ravel())
        body.add_geom(name=f"obj{k}_col{i}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name,
                      rgba=[0, 0, 0, 0], group=COLLISION_GROUP, density=density, **contact)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random (3, 3) rotation (Shoemake's quaternion method)."""
    u1, u2, u3 = rng.random(3)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    x, y, z, w = a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def drop_poses(objects: Sequence[ObjectModel], rng: np.random.Generator, config: SceneConfig,
               pile: bool = False) -> list[Pose]:
    """Random ``T_world_obj`` above the table whose bounding spheres do not overlap.

    Each object takes a uniformly random orientation and a uniformly random (x, y) in the drop
    area. Spread (the default): its bounding sphere is placed on the table at an (x, y) where it
    overlaps no sphere placed so far (tried 30 times), else stacked above everything placed so
    far. ``pile``: at its (x, y), at the lowest height where its sphere clears every sphere placed
    so far -- the objects fall onto one another and settle into a heap, as when they are poured
    out of a box (VGN's "pile" scenes). Either way no two objects start in contact.
    """
    placed: list[tuple[np.ndarray, float]] = []  # (sphere centre [m], radius [m])
    poses = []
    h, gap = config.drop_half_extent, config.drop_clearance
    for obj in objects:
        R = random_rotation(rng)
        c_obj, r = obj.bounding_sphere
        z0 = config.table_top_z + r + gap
        centre = None
        if pile:
            xy = rng.uniform(-h, h, 2)
            z = z0
            for c, rc in placed:  # the lowest z where the spheres are apart over this (x, y)
                reach = r + rc + gap
                dxy = float(np.linalg.norm(xy - c[:2]))
                if dxy < reach:
                    z = max(z, c[2] + np.sqrt(reach ** 2 - dxy ** 2) + 1e-6)
            centre = np.array([*xy, z])
        else:
            for _ in range(30):
                cand = np.array([*rng.uniform(-h, h, 2), z0])
                if all(np.linalg.norm(cand - c) > r + rc + gap for c, rc in placed):
                    centre = cand
                    break
        if centre is None:
            top = max(c[2] + rc for c, rc in placed)
            centre = np.array([*rng.uniform(-h, h, 2), top + r + gap])
        placed.append((centre, r))
        poses.append(Pose(R, centre - R @ c_obj))
    return poses
