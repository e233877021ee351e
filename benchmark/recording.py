"""Episode recordings in Rerun (``t6d bench --record``, ``t6d bench show``): one ``.rrd`` file per chosen
episode, on the episode's own simulated-time timeline ``sim_time`` [s] (0 = the attempt's start).

What a recording holds (entity paths; world frame z up, metres; cameras OpenCV, Rerun's RDF):

- ``world/bodies/<body>``: every body of the compiled scene that carries a visual geom -- the table,
  the objects, the gripper's links, a tray -- its geoms logged once from the compiled ``MjModel``
  (meshes from ``mesh_vert`` / ``mesh_face``, boxes, spheres, capsules, cylinders, ellipsoids; the
  scenes are built in memory with ``MjSpec``, so there is no file a loader could read) and its pose
  every ``step_period`` of simulated time (``data.xpos`` / ``xquat``);
- ``world/truth``: the target's model mesh at its true pose when the image was taken (green);
- ``world/estimates/<object>``: each estimate's model mesh (the target's orange, others grey) at its
  time -- the first frame's at 0, a closed loop's at each frame's time (its re-plans);
- ``world/<camera>_camera``: the camera the estimator received a frame from (``scene``, ``wrist``),
  its pose and pinhole, the frame's RGB and depth when the estimator read images, the detections'
  boxes on the image;
- ``world/grasp``: the grasp executed (its pads as boxes at the grasp, the approach as an arrow from
  the approach start); ``world/pinch_path``: the pinch point's path; ``world/contacts``: the first
  touch of a pad on the target and the closing;
- ``world/obstacles``: the collision scene a pile's grasp was planned among;
- ``outcome``: the outcome, its detail and the pose errors, as text.

Beside each kept recording a thumbnail (``<name>.png``, what ``report.html`` shows for a failed
episode): the first frame -- the estimator's RGB, or a noise-free render of the same camera for an
estimator that read none -- with the true (green) and the first estimate's (orange) silhouettes drawn
in, the model meshes projected through the camera.

Recording never changes a record: it renders nothing and draws no random numbers, it only reads what
the episode computed (the frames the estimator received, the scene's state). rerun-sdk is an optional
extra (``pip install -e ".[viz]"``), pinned to a version range because ``.rrd`` files do not promise to
open across versions; the benchmark only saves files, never spawns a viewer or opens a connection.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np



class RecordingError(ValueError):
    """A recording cannot be made: rerun-sdk missing or of another version, a bad ``--record``."""

RERUN_VERSIONS = (0, 47)  # the rerun-sdk minor series the recordings are written with (pyproject's viz extra)
INSTALL_HINT = 'pip install -e ".[viz]"'
RECORD_MODES = ("failures", "all")
STEP_PERIOD = 0.05  # [s] of simulated time between logged body poses (20 Hz)
TRUTH_COLOUR, TARGET_COLOUR, OTHER_COLOUR = (40, 200, 70), (255, 140, 0), (150, 150, 150)


def require_rerun():
    """The ``rerun`` module, or a one-line :class:`RecordingError` saying how to install it."""
    try:
        import rerun
    except ImportError:
        raise RecordingError(f"recording needs rerun-sdk {RERUN_VERSIONS[0]}.{RERUN_VERSIONS[1]}.x: "
                             f"{INSTALL_HINT}") from None
    version = tuple(int(v) for v in rerun.__version__.split(".")[:2])
    if version != RERUN_VERSIONS:
        raise RecordingError(f"recording needs rerun-sdk {RERUN_VERSIONS[0]}.{RERUN_VERSIONS[1]}.x (found "
                             f"{rerun.__version__}; .rrd files do not open across versions): {INSTALL_HINT}")
    return rerun


@dataclass(frozen=True)
class RecordChoice:
    """Which episodes get a recording: ``failures`` (every episode whose task did not succeed), ``all``,
    or the episodes of ``keys``."""

    mode: str
    keys: frozenset[str] = field(default_factory=frozenset)

    @classmethod
    def parse(cls, text: str, known_keys=()) -> RecordChoice:
        """``failures``, ``all`` or ``KEY[,KEY...]`` (keys of ``known_keys``, the grid's; a pile's key holds
        commas, so the list is read greedily against the known keys). A ``ValueError`` in one line."""
        text = text.strip()
        if text in RECORD_MODES:
            return cls(text)
        known = sorted(set(known_keys), key=len, reverse=True)
        keys, rest = [], text
        while rest:
            match = next((k for k in known if rest == k or rest.startswith(k + ",")), None)
            if match is None:
                head = rest.split(",")[0]
                raise ValueError(f"--record: {head!r} is neither failures, all nor a key of this grid "
                                 f"(keys look like {known[-1]!r})" if known else
                                 f"--record: {head!r} is neither failures, all nor a key of this grid")
            keys.append(match)
            rest = rest[len(match) + 1:]
        return cls("keys", frozenset(keys))

    def wants(self, record: dict) -> bool:
        """Whether the episode of ``record`` (a ``benchmark.record`` dict) is recorded."""
        if self.mode == "all":
            return True
        if self.mode == "failures":
            return not record.get("success", False)
        return record.get("key") in self.keys


def recording_path(folder: str | os.PathLike, key: str) -> Path:
    """Where the recording of episode ``key`` lives in ``folder``: its key made a file name."""
    safe = "".join(c if c.isalnum() or c in "-_.=" else "_" for c in key)
    return Path(folder) / f"{safe}.rrd"


def _quat_xyzw(wxyz: np.ndarray) -> list[float]:
    return [float(wxyz[1]), float(wxyz[2]), float(wxyz[3]), float(wxyz[0])]


def _rot_xyzw(R: np.ndarray) -> list[float]:
    from sim.camera import mat_to_quat_wxyz

    return _quat_xyzw(mat_to_quat_wxyz(R))


class EpisodeRecorder:
    """Logs one episode into a Rerun recording saved at ``path`` (written while the episode runs,
    kept or removed by :meth:`finish`). The task env calls :meth:`scene`, :meth:`estimate`,
    :meth:`step` and :meth:`attempt` (``envs.task_env.YCBGraspTaskEnv.recorder``)."""

    def __init__(self, path: str | os.PathLike, key: str, step_period: float = STEP_PERIOD) -> None:
        rr = require_rerun()
        self.rr, self.path, self.key, self.step_period = rr, Path(path), key, step_period
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(self.path.name + ".partial")
        self.rec = rr.RecordingStream("t6d-grasp", recording_id=key)
        self.rec.save(str(self._partial))
        self.t0 = 0.0
        self._next_step = 0.0
        self._bodies: list[int] = []
        self._path: list[np.ndarray] = []
        self._touched = False
        self._meshes_logged: set[str] = set()
        self._thumb = None  # (rgb, K, T_world_cam, target model, T_world_true, T_world_estimate or None)

    # -- time ---------------------------------------------------------------------------------
    def _at(self, t: float) -> None:
        self.rec.set_time("sim_time", duration=max(0.0, float(t)))

    # -- geometry -----------------------------------------------------------------------------
    def _log_geoms(self, model) -> None:
        """Every visual geom of the compiled model, under its body, once (static)."""
        import mujoco

        rr, rec = self.rr, self.rec
        T = mujoco.mjtGeom
        MESH, BOX, PLANE, SPHERE, ELLIPSOID, CAPSULE, CYLINDER = (int(k) for k in (
            T.mjGEOM_MESH, T.mjGEOM_BOX, T.mjGEOM_PLANE, T.mjGEOM_SPHERE, T.mjGEOM_ELLIPSOID, T.mjGEOM_CAPSULE,
            T.mjGEOM_CYLINDER))
        bodies = set()
        for g in range(model.ngeom):
            if model.geom_group[g] > 2 or model.geom_rgba[g, 3] == 0:
                continue
            b = int(model.geom_bodyid[g])
            path = f"world/bodies/{self._body_name(model, b)}/geom{g}"
            colour = (np.clip(model.geom_rgba[g, :3], 0, 1) * 255).astype(np.uint8)
            kind, size = int(model.geom_type[g]), model.geom_size[g]
            if kind == MESH:
                m = int(model.geom_dataid[g])
                va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
                fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
                shape = rr.Mesh3D(vertex_positions=model.mesh_vert[va:va + vn], triangle_indices=model.mesh_face[fa:fa + fn],
                                  albedo_factor=colour)
            elif kind in (BOX, PLANE):
                half = size if kind == BOX else [size[0] or 1.0, size[1] or 1.0, 0.001]
                shape = rr.Boxes3D(half_sizes=[half], colors=[colour], fill_mode="solid")
            elif kind in (SPHERE, ELLIPSOID):
                radii = [size[0]] * 3 if kind == SPHERE else size
                shape = rr.Ellipsoids3D(half_sizes=[radii], colors=[colour], fill_mode="solid")
            elif kind == CAPSULE:
                shape = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                      colors=[colour])
            elif kind == CYLINDER:
                shape = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[colour], fill_mode="solid")
            else:
                continue
            rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=_quat_xyzw(model.geom_quat[g])),
                    static=True)
            rec.log(path + "/shape", shape, static=True)
            bodies.add(b)
        self._bodies = sorted(bodies)

    @staticmethod
    def _body_name(model, b: int) -> str:
        name = model.body(b).name or f"body{b}"
        return name.replace("/", "_")

    def _log_bodies(self, model, data) -> None:
        for b in self._bodies:
            if b == 0:  # the world body's geoms (table, walls) never move
                continue
            self.rec.log(f"world/bodies/{self._body_name(model, b)}",
                         self.rr.Transform3D(translation=data.xpos[b], quaternion=_quat_xyzw(data.xquat[b])))

    def _log_object(self, path: str, obj, T_world_obj, colour) -> None:
        """``obj``'s model mesh (once per path, static) at ``T_world_obj`` (a ``sim.pose.Pose``)."""
        rr = self.rr
        if path not in self._meshes_logged:
            mesh = obj.mesh
            self.rec.log(path + "/mesh", rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                                                   triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                                                   albedo_factor=colour), static=True)
            self._meshes_logged.add(path)
        self.rec.log(path, rr.Transform3D(translation=T_world_obj.t, quaternion=_rot_xyzw(T_world_obj.R)))

    def _log_camera(self, name: str, frame, images: bool) -> None:
        rr = self.rr
        path = f"world/{name}_camera"
        T = frame.T_world_cam
        self.rec.log(path, rr.Transform3D(translation=T.t, quaternion=_rot_xyzw(T.R)))
        h, w = frame.depth.shape[:2]
        self.rec.log(path + "/image", rr.Pinhole(image_from_camera=frame.K, resolution=[w, h],
                                                 camera_xyz=rr.ViewCoordinates.RDF))
        if images:
            self.rec.log(path + "/image/rgb", rr.Image(frame.rgb))
            self.rec.log(path + "/image/depth", rr.DepthImage(frame.depth, meter=1.0))

    # -- the episode's hooks ------------------------------------------------------------------
    def scene(self, world, frame) -> None:
        """After the reset: the scene's geometry, the bodies at rest, the target's true pose, the first frame."""
        model, data = world.scene.model, world.scene.data
        self.t0 = float(data.time)
        self._at(0.0)
        self._log_geoms(model)
        self._log_bodies(model, data)
        target = world.scene.objects[world.target_k]
        self._log_object("world/truth", target, world.T_world_target_rest, TRUTH_COLOUR)
        self._log_camera("scene", frame, bool(frame.images))
        self._next_step = self.step_period
        # the thumbnail's image: the frame's, or the scene camera's noise-free render (no generator drawn)
        rgb = frame.rgb if frame.images else world.renderer.render(images=True).rgb
        self._thumb = [rgb.copy(), frame.K, frame.T_world_cam, target, world.T_world_target_rest, None]

    def estimate(self, world, frame, detections, camera: str, t: float, images: bool) -> None:
        """A frame the estimator received at ``t`` [s] (``camera`` ``scene`` or ``wrist``) and its estimates."""
        rr = self.rr
        self._at(t)
        if camera != "scene" or t > 0:
            self._log_camera(camera, frame, images)
        boxes = [d.box_xyxy for d in detections if d.box_xyxy is not None]
        path = f"world/{camera}_camera/image/detections"
        if boxes:
            self.rec.log(path, rr.Boxes2D(array=np.asarray(boxes, dtype=np.float32), array_format=rr.Box2DFormat.XYXY,
                                          labels=[world.library.by_id(d.obj_id).name for d in detections
                                                  if d.box_xyxy is not None]))
        else:
            self.rec.log(path, rr.Clear(recursive=False))
        target_id = world.scene.objects[world.target_k].obj_id
        first = next((d for d in detections if d.obj_id == target_id and np.all(np.isfinite(d.T_cam_obj.t))), None)
        if self._thumb is not None and self._thumb[5] is None and first is not None:
            self._thumb[5] = frame.T_world_cam @ first.T_cam_obj
        for d in detections:
            if not np.all(np.isfinite(d.T_cam_obj.t)) or not np.all(np.isfinite(d.T_cam_obj.R)):
                continue
            obj = world.library.by_id(d.obj_id)
            self._log_object(f"world/estimates/{obj.name}", obj, frame.T_world_cam @ d.T_cam_obj,
                             TARGET_COLOUR if d.obj_id == target_id else OTHER_COLOUR)

    def step(self, world) -> None:
        """After a control step: the pinch point's path, the first touch, the bodies every ``step_period``."""
        model, data, h = world.scene.model, world.scene.data, world.handles
        t = float(data.time) - self.t0
        pinch = data.site_xpos[h.pinch_site].copy()
        if not self._touched:
            k = world.target_k
            left, right = h.pad_contacts(model, data, lambda g: world.scene.geom_instance[g] == k)
            if left or right:
                self._touched = True
                self._at(t)
                self.rec.log("world/contacts/first_touch", self.rr.Points3D([pinch], radii=0.006, colors=[(255, 0, 0)],
                                                                             labels=["first touch"]))
        if t + 1e-9 >= self._next_step:
            self._next_step += self.step_period
            self._at(t)
            self._log_bodies(model, data)
            self._path.append(pinch)
            self.rec.log("world/pinch_path", self.rr.LineStrips3D([np.asarray(self._path)], radii=0.002,
                                                                 colors=[(60, 120, 255)]))

    def attempt(self, world, result) -> None:
        """After the attempt: the grasp executed, the closing, the collision scene, the outcome."""
        from sim.pose import Pose

        rr = self.rr
        self._at(float(result.sim_time))
        ex = result.execution
        if ex is not None and ex.T_world_grasp_final is not None:
            T = Pose.from_matrix(ex.T_world_grasp_final)
            hand = world.hand
            width = hand.stroke
            half = [[0.003, hand.pad_half_y, hand.pad_length / 2]] * 2
            centres = [T.R @ np.array([s * 0.5 * width, 0.0, hand.tip_z_open - hand.pad_length / 2]) + T.t
                       for s in (-1, 1)]
            self.rec.log("world/grasp/pads", rr.Boxes3D(half_sizes=half, centers=centres,
                                                        quaternions=[_rot_xyzw(T.R)] * 2, colors=[(255, 0, 200)] * 2),
                         static=True)
            start = world.config.execution.approach_start
            self.rec.log("world/grasp/approach", rr.Arrows3D(origins=[T.t - start * T.R[:, 2]], vectors=[start * T.R[:, 2]],
                                                             colors=[(255, 0, 200)]), static=True)
            if ex.time_to_grasp is not None:
                self._at(float(ex.time_to_grasp))
                self.rec.log("world/contacts/closed", rr.Points3D([T.t], radii=0.006, colors=[(255, 200, 0)],
                                                                   labels=["closed"]))
        obstacles = getattr(world, "last_obstacles", None)
        if obstacles is not None and len(obstacles):
            self.rec.log("world/obstacles", rr.Points3D(np.asarray(obstacles, dtype=np.float32), radii=0.002,
                                                       colors=[(200, 60, 60)]), static=True)

    def finish(self, record: dict[str, Any], keep: bool) -> Path | None:
        """Write the outcome, close the file; keep it at :attr:`path` (``keep``) or remove it."""
        rr = self.rr
        lines = [f"# {record.get('outcome', '')}", "", record.get("detail", "") or "", "",
                 f"key: `{self.key}`", f"estimator: {record.get('estimator', '')}", f"object: {record.get('object', '')}"]
        for name, unit in (("trans_err_mm", "mm"), ("rot_err_deg", "deg"), ("ray_err_mm", "mm"), ("lateral_err_mm", "mm"),
                           ("place_pos_err_mm", "mm"), ("place_yaw_err_deg", "deg"), ("place_tilt_deg", "deg")):
            v = record.get(name)
            if v is not None:
                lines.append(f"{name}: {v:.2f} {unit}")
        for name in ("n_estimates", "n_replans", "grasp_switches"):  # a closed loop's re-plans
            if record.get(name) is not None:
                lines.append(f"{name}: {record[name]}")
        self.rec.log("outcome", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN), static=True)
        self.rec.flush()
        self.rec.disconnect()
        if keep:
            self._partial.replace(self.path)
            if self._thumb is not None:
                write_thumbnail(self.path.with_suffix(".png"), *self._thumb)
            return self.path
        self.discard()
        return None

    def discard(self) -> None:
        """Remove the file being written (an episode not chosen, or one that raised)."""
        try:
            self.rec.disconnect()
        except Exception:  # already disconnected
            pass
        self._partial.unlink(missing_ok=True)


def silhouette(points_h: np.ndarray, faces: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: the triangles ``faces`` of the camera-frame vertices ``points_h`` (N, 3) [m]
    projected through ``K`` and filled (no occlusion; vertices behind the camera dropped)."""
    import cv2

    from sim.camera import Intrinsics

    mask = np.zeros(shape, dtype=np.uint8)
    front = points_h[:, 2] > 1e-3
    uv = Intrinsics.from_K(K, shape[1], shape[0]).project(np.where(front[:, None], points_h, [0.0, 0.0, 1.0]))
    tris = faces[front[faces].all(axis=1)]
    if len(tris):
        cv2.fillPoly(mask, list(np.round(uv[tris]).astype(np.int32)), 1)
    return mask.astype(bool)


def write_thumbnail(path: Path, rgb: np.ndarray, K: np.ndarray, T_world_cam, obj, T_world_true, T_world_est,
                    width: int = 320) -> None:
    """The first frame with the true (green) and estimated (orange) outlines of ``obj``, ``width`` px wide."""
    import cv2

    img = np.ascontiguousarray(rgb[..., :3]).copy()
    v, f = np.asarray(obj.mesh.vertices), np.asarray(obj.mesh.faces)
    for T, colour in ((T_world_true, TRUTH_COLOUR), (T_world_est, TARGET_COLOUR)):
        if T is None:
            continue
        T_cam = T_world_cam.inverse() @ T
        mask = silhouette(v @ T_cam.R.T + T_cam.t, f, K, img.shape[:2]).astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, colour, 2)
    h = int(round(img.shape[0] * width / img.shape[1]))
    small = cv2.resize(img, (width, h), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(path), cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
