"""Headless rendering of a :class:`sim.scene.Scene` with ``mujoco.Renderer``: RGB, depth in
metres, per-object instance masks, and the ground truth of every object.

The OpenGL backend is MuJoCo's choice, set by ``MUJOCO_GL`` (``egl`` on a machine without a
display; with no GPU, EGL renders through Mesa's llvmpipe). Frames: poses ``T_cam_obj`` are
in the OpenCV camera frame (x right, y down, z forward), metres. Depth is the z coordinate
in that frame [m] (not the ray length). Boxes are BOP's ``(x, y, w, h)`` [px] from bop_toolkit's
``misc.calc_2d_bbox``: (x, y) the top-left pixel, ``w = x_max - x_min``, ``h = y_max - y_min``
of the pixel indices, so the box covers columns x .. x + w and rows y .. y + h inclusive;
``(-1, -1, -1, -1)`` for an empty mask. :func:`sim.bop.bbox_xywh_to_xyxy` converts them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.pose import Pose
from sim.scene import CAMERA_NAME, VISUAL_GROUP, Scene

_ISOLATE_GROUP = 5  # geom group used to draw one object alone (for its full silhouette)


@dataclass(frozen=True, eq=False)
class ObjectGroundTruth:
    """Ground truth of one object instance in one image.

    obj_id: BOP id; T_cam_obj: pose, OpenCV camera frame [m];
    mask: (H, W) bool full silhouette (as if unoccluded); mask_visib: (H, W) bool visible part;
    bbox_obj / bbox_visib: (x, y, w, h) [px] of ``mask`` / ``mask_visib``;
    px_count_all / px_count_valid / px_count_visib: pixels in ``mask`` / in ``mask`` with
    depth > 0 / in ``mask_visib``; visib_fract: px_count_visib / px_count_all (0 if unseen).
    """

    obj_id: int
    T_cam_obj: Pose
    mask: np.ndarray
    mask_visib: np.ndarray
    bbox_obj: tuple[int, int, int, int]
    bbox_visib: tuple[int, int, int, int]
    px_count_all: int
    px_count_valid: int
    px_count_visib: int
    visib_fract: float


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered image with its ground truth.

    rgb: (H, W, 3) uint8; depth: (H, W) float32 [m]; instance: (H, W) int16 instance index
    into ``objects`` per pixel, -1 elsewhere; K: (3, 3) float64 intrinsics [px];
    T_world_cam: OpenCV camera pose in the world; objects: one entry per scene object.
    """

    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    K: np.ndarray
    T_world_cam: Pose
    objects: tuple[ObjectGroundTruth, ...]

    @property
    def visible(self) -> tuple[ObjectGroundTruth, ...]:
        """The objects with at least one visible pixel."""
        return tuple(o for o in self.objects if o.px_count_visib > 0)


def mask_bbox(mask: np.ndarray, offset: tuple[int, int] = (0, 0)) -> tuple[int, int, int, int]:
    """BOP (x, y, w, h) [px] of the True pixels of ``mask``: w = x_max - x_min and
    h = y_max - y_min (bop_toolkit misc.calc_2d_bbox, not clipped), ``(-1, -1, -1, -1)`` if
    none. ``offset`` (dx, dy) [px] is subtracted from x and y (a canvas's shift)."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return (-1, -1, -1, -1)
    x0, y0 = int(xs.min()), int(ys.min())
    return (x0 - offset[0], y0 - offset[1], int(xs.max()) - x0, int(ys.max()) - y0)


class SceneRenderer:
    """Renders a scene's camera. One OpenGL context per instance: ``close()`` it (or use
    ``with``). ``shadows`` toggles shadows (on: realism; off: ~2x faster RGB with one
    shadow-casting light)."""

    def __init__(self, scene: Scene, shadows: bool = True, full_masks: bool = True) -> None:
        import mujoco

        self.scene = scene
        self.shadows = shadows
        self.full_masks = full_masks
        intr = scene.intrinsics
        self._renderer = mujoco.Renderer(scene.model, height=intr.height, width=intr.width)
        self._option = mujoco.MjvOption()
        self._isolate_option = mujoco.MjvOption()
        self._isolate_option.geomgroup[:] = 0
        self._isolate_option.geomgroup[_ISOLATE_GROUP] = 1
        self._visual_geoms = [np.flatnonzero((scene.geom_instance == k) & (scene.model.geom_group == VISUAL_GROUP))
                              for k in range(len(scene.objects))]
        self._hull_points: dict[int, np.ndarray] = {}

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._renderer.close()

    def _update(self, option) -> None:
        import mujoco

        self._renderer.update_scene(self.scene.data, camera=CAMERA_NAME, scene_option=option)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows

    def render_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8."""
        self._update(self._option)
        return self._renderer.render()

    def render_depth(self) -> np.ndarray:
        """(H, W) float32 depth [m] along the optical axis."""
        self._update(self._option)
        self._renderer.enable_depth_rendering()
        try:
            return self._renderer.render().astype(np.float32)
        finally:
            self._renderer.disable_depth_rendering()

    def render_instances(self, option=None) -> np.ndarray:
        """(H, W) int16: the instance index of the object seen at each pixel, -1 elsewhere."""
        import mujoco

        self._update(option or self._option)
        self._renderer.enable_segmentation_rendering()
        try:
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        geom, objtype = seg[..., 0], seg[..., 1]
        is_geom = (geom >= 0) & (objtype == int(mujoco.mjtObj.mjOBJ_GEOM))
        out = np.full(geom.shape, -1, dtype=np.int16)
        out[is_geom] = self.scene.geom_instance[geom[is_geom]]
        return out

    def render_full_mask(self, k: int) -> np.ndarray:
        """(H, W) bool silhouette of instance ``k`` drawn alone (nothing occludes it)."""
        return self.render_full_masks([k])[k]

    def render_full_masks(self, ks, T_cam_objs=None) -> dict[int, np.ndarray]:
        """Full silhouettes of the instances ``ks``, drawing together in one pass the objects
        whose image boxes do not overlap (they cannot hide each other). Returns {k: mask}."""
        scene = self.scene
        if T_cam_objs is None:
            T_cam_world = scene.T_world_cam.inverse()
            T_cam_objs = [T_cam_world @ scene.T_world_obj(i) for i in range(len(scene.objects))]
        passes: list[tuple[list[int], list]] = []  # (instances, their boxes) drawn together
        for k in ks:
            box = self._image_box(k, T_cam_objs[k])
            for members, boxes in passes:
                if box is not None and all(b is not None and not _overlap(box, b) for b in boxes):
                    members.append(k)
                    boxes.append(box)
                    break
            else:
                passes.append(([k], [box]))
        groups = scene.model.geom_group
        masks = {}
        for members, _ in passes:
            geoms = np.concatenate([self._visual_geoms[k] for k in members])
            groups[geoms] = _ISOLATE_GROUP
            try:
                inst = self.render_instances(self._isolate_option)
            finally:
                groups[geoms] = VISUAL_GROUP
            for k in members:
                masks[k] = inst == k
        return masks

    def render(self) -> Frame:
        """RGB + depth + instance masks + ground truth of every object, from the scene camera."""
        scene = self.scene
        rgb = self.render_rgb()
        depth = self.render_depth()
        instance = self.render_instances()
        T_world_cam = scene.T_world_cam
        T_cam_world = T_world_cam.inverse()
        T_cam_objs = [T_cam_world @ scene.T_world_obj(k) for k in range(len(scene.objects))]
        need = [k for k in range(len(scene.objects)) if self.full_masks
                and self._image_box(k, T_cam_objs[k]) != (0, 0, 0, 0)]
        full = self.render_full_masks(need, T_cam_objs) if need else {}
        gts = []
        for k, obj in enumerate(scene.objects):
            mask_visib = instance == k
            mask = full[k] | mask_visib if k in full else mask_visib.copy()
            n_all, n_visib = int(mask.sum()), int(mask_visib.sum())
            gts.append(ObjectGroundTruth(
                obj_id=obj.obj_id, T_cam_obj=T_cam_objs[k], mask=mask, mask_visib=mask_visib,
                bbox_obj=mask_bbox(mask), bbox_visib=mask_bbox(mask_visib), px_count_all=n_all,
                px_count_valid=int((mask & (depth > 0)).sum()), px_count_visib=n_visib,
                visib_fract=n_visib / n_all if n_all else 0.0,
            ))
        return Frame(rgb, depth, instance, scene.intrinsics.K, T_world_cam, tuple(gts))

    def _image_box(self, k: int, T_cam_obj: Pose) -> tuple[int, int, int, int] | None:
        """Pixel box (x0, y0, x1, y1) of instance ``k``'s projected hull vertices, 2 px margin,
        clipped to the image; (0, 0, 0, 0) when out of view; None when part of the object is
        behind the camera plane (box unknown)."""
        if k not in self._hull_points:
            self._hull_points[k] = np.asarray(self.scene.objects[k].mesh.convex_hull.vertices)
        p = T_cam_obj.transform_points(self._hull_points[k])  # [V, 3]
        if np.all(p[:, 2] <= 0):
            return (0, 0, 0, 0)
        if np.any(p[:, 2] <= 1e-3):
            return None
        uv = self.scene.intrinsics.project(p)  # [V, 2]
        w, h = self.scene.intrinsics.width, self.scene.intrinsics.height
        x0, y0 = np.floor(uv.min(axis=0)) - 2
        x1, y1 = np.ceil(uv.max(axis=0)) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
        return (0, 0, 0, 0) if x0 >= x1 or y0 >= y1 else (int(x0), int(y0), int(x1), int(y1))


def _overlap(a, b) -> bool:
    """Whether boxes (x0, y0, x1, y1) overlap."""
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
