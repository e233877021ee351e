"""One rigid object of the library (:class:`ObjectModel`) and the geometry every loader needs:
model points sampled on the surface, the mesh diameter, the published YCB masses.

Frames and units: the **YCB-Video model frame**, **metres** (BOP ``ycbv`` uses the same frame
in millimetres; readers convert with ``sim.units.mm_to_m``), masses [kg].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

NUM_MODEL_POINTS = 1500

# Masses [kg] from the YCB object set's published weights (Calli et al., IEEE RAM 2015, Table I).
YCB_MASSES_KG: dict[str, float] = {
    "002_master_chef_can": 0.414, "003_cracker_box": 0.411, "004_sugar_box": 0.514,
    "005_tomato_soup_can": 0.349, "006_mustard_bottle": 0.603, "007_tuna_fish_can": 0.171,
    "008_pudding_box": 0.187, "009_gelatin_box": 0.097, "010_potted_meat_can": 0.370,
    "011_banana": 0.066, "019_pitcher_base": 0.178, "021_bleach_cleanser": 1.131,
    "024_bowl": 0.147, "025_mug": 0.118, "035_power_drill": 0.895, "036_wood_block": 0.729,
    "037_scissors": 0.082, "040_large_marker": 0.0158, "051_large_clamp": 0.125,
    "052_extra_large_clamp": 0.202, "061_foam_brick": 0.028,
}
_DEFAULT_MASS_KG = 0.2


@dataclass(eq=False)
class ObjectModel:
    """One rigid object, everything in its model frame [m].

    Attributes:
        name: YCB-Video name (``"024_bowl"``) or ``"standin_<name>"`` for a stand-in.
        obj_id: BOP id, 1-21 in BOP ycbv order (a stand-in takes the id of what it mimics).
        mesh: visual/geometric mesh (``trimesh.Trimesh``), model frame, metres.
        points: (1500, 3) float64 model points [m] sampled on the surface with seed ``obj_id``.
        diameter: largest distance between two mesh vertices [m].
        symmetric: symmetry flag under the library's convention (PoseCNN's five by default).
        mass: [kg] (YCB published weight).
        mesh_path: file MuJoCo can load directly (OBJ, with ``vt`` lines for the texture),
            or None to hand MuJoCo the vertex arrays of ``mesh``.
        texture_path: PNG texture of ``mesh_path`` or None (then ``rgba`` is used).
        rgba: colour when untextured.
        is_standin: True for the embedded primitive stand-ins.
        primitive: for stand-ins, ``("box", ex, ey, ez)`` or ``("cylinder", r, h)`` [m].
        symmetries_mm: the model's symmetry transformations as a BOP ``models_info.json`` entry gives
            them (``symmetries_discrete``, ``symmetries_continuous``; translations and offsets in
            [mm]), or None when none are declared (the stand-ins; a folder that gives none). BOP's
            MSSD / MSPD take the minimum over them (``t6d.bop_errors``).
    """

    name: str
    obj_id: int
    mesh: Any
    points: np.ndarray
    diameter: float
    symmetric: bool
    mass: float
    mesh_path: Path | None = None
    texture_path: Path | None = None
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    is_standin: bool = False
    primitive: tuple | None = None
    symmetric_posecnn: bool = False
    symmetric_bop: bool = False
    symmetries_mm: dict | None = None
    _collision: dict = field(default_factory=dict, repr=False)
    _surface: dict = field(default_factory=dict, repr=False)

    def collision_parts(self, settings=None):
        """Convex parts for collision (list of ``(vertices (V, 3) [m], faces (F, 3))``).

        Computed by :func:`sim.collision.convex_parts` (coacd or one hull), memoised here and
        cached on disk.
        """
        from sim.collision import CollisionSettings, convex_parts

        settings = settings or CollisionSettings()
        if settings not in self._collision:
            self._collision[settings] = convex_parts(self, settings)
        return self._collision[settings]

    def surface_points(self, spacing: float, oversample: float = 4.0) -> np.ndarray:
        """(N, 3) points [m] covering the surface about ``spacing`` apart, memoised: ``oversample x
        area / spacing^2`` uniform samples (seed ``obj_id``) thinned to one per ``spacing`` voxel.
        The oversampling leaves few of the surface's voxels empty (e^-4, where one sample per voxel
        leaves e^-1): at 4 mm no point of a YCB-Video surface is more than 4.2-5.2 mm from a kept
        one (3.5 mm for 99 % of it), where the 1,500 :attr:`points` leave holes of 9-15 mm on the
        boxes -- what a collision test with a 4 mm margin needs."""
        key = (float(spacing), float(oversample))
        if key not in self._surface:
            import trimesh

            n = max(NUM_MODEL_POINTS, int(np.ceil(oversample * float(self.mesh.area) / spacing ** 2)))
            samples, _ = trimesh.sample.sample_surface(self.mesh, n, seed=self.obj_id)
            self._surface[key] = voxel_thin(np.ascontiguousarray(samples, dtype=np.float64), spacing)
        return self._surface[key]

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,) [m] in the model frame, radius [m]) enclosing every vertex."""
        v = np.asarray(self.mesh.vertices)
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        return centre, float(np.linalg.norm(v - centre, axis=1).max())


def sample_model_points(mesh, seed: int, count: int = NUM_MODEL_POINTS) -> np.ndarray:
    """(count, 3) float64 points [m] sampled uniformly on the surface, reproducibly for ``seed``."""
    import trimesh

    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.ascontiguousarray(points, dtype=np.float64)


def voxel_thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point per occupied cube of edge ``voxel`` [m] (the first in input order)."""
    if len(points) == 0 or voxel <= 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def mesh_diameter(mesh) -> float:
    """Largest distance between two vertices [m] (exact: taken over the convex-hull vertices)."""
    from scipy.spatial.distance import pdist

    hull = np.asarray(mesh.convex_hull.vertices)
    return float(pdist(hull).max())
