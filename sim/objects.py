"""The object library: the 21 YCB-Video objects (or primitive stand-ins) with their meshes,
model points, diameters, symmetry flags, masses and textures.

Frames and units: every mesh and point is in the **YCB-Video model frame**, in **metres**
(BOP ``ycbv`` uses the same frame in millimetres; the mm -> m conversion happens here, in
``_load_bop``, and nowhere else on the reading side).

Layouts read by :meth:`ObjectLibrary.load`:

(a) a BOP models folder: ``models_info.json`` + ``obj_000001.ply`` ... (mm);
(b) a YCB-Video models folder: ``<name>/textured.obj`` (+ ``texture_map.png``), metres;
(c) a folder like ``../shared/ycb``: layout (b) plus a ``manifest.json``.

:meth:`ObjectLibrary.from_env` reads ``$T6D_MODELS_DIR``; when it is unset it returns the
embedded primitive stand-ins (boxes and cylinders with YCB-like sizes, names ``standin_*``).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from sim.errors import MeshError, ModelFolderError
from sim.ycbv import BOP_SYMMETRIC_IDS, POSECNN_SYMMETRIC_IDS, YCBV_NAMES  # noqa: F401  (re-exported)

log = logging.getLogger(__name__)

MODELS_ENV_VAR = "T6D_MODELS_DIR"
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

Symmetry = Literal["posecnn", "bop"]

# Stand-ins: (YCB object mimicked, kind, size [m]) -- box: full extents x y z; cylinder: radius, height.
_STANDINS: tuple[tuple[str, str, tuple[float, ...], tuple[float, float, float]], ...] = (
    ("002_master_chef_can", "cylinder", (0.051, 0.139), (0.2, 0.3, 0.8)),
    ("003_cracker_box", "box", (0.060, 0.158, 0.210), (0.8, 0.2, 0.1)),
    ("004_sugar_box", "box", (0.038, 0.089, 0.175), (0.9, 0.9, 0.3)),
    ("005_tomato_soup_can", "cylinder", (0.033, 0.101), (0.8, 0.1, 0.1)),
    ("007_tuna_fish_can", "cylinder", (0.0425, 0.033), (0.3, 0.4, 0.9)),
    ("008_pudding_box", "box", (0.035, 0.110, 0.089), (0.5, 0.3, 0.1)),
    ("009_gelatin_box", "box", (0.028, 0.085, 0.073), (0.9, 0.3, 0.5)),
    ("010_potted_meat_can", "box", (0.050, 0.097, 0.082), (0.2, 0.5, 0.8)),
    ("036_wood_block", "box", (0.085, 0.085, 0.200), (0.8, 0.6, 0.4)),
    ("061_foam_brick", "box", (0.050, 0.075, 0.050), (0.9, 0.2, 0.2)),
)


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
    _collision: dict = field(default_factory=dict, repr=False)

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

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,) [m] in the model frame, radius [m]) enclosing every vertex."""
        v = np.asarray(self.mesh.vertices)
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        return centre, float(np.linalg.norm(v - centre, axis=1).max())


class ObjectLibrary:
    """An ordered set of :class:`ObjectModel`, looked up by BOP id or by name."""

    def __init__(self, objects: Iterable[ObjectModel], source: str = "") -> None:
        self._objects = sorted(objects, key=lambda o: o.obj_id)
        self.source = source
        self._by_id = {o.obj_id: o for o in self._objects}
        self._by_name = {o.name: o for o in self._objects}
        if len(self._by_id) != len(self._objects):
            raise ModelFolderError(f"{source}: duplicate object ids {[o.obj_id for o in self._objects]}")
        if not self._objects:
            raise ModelFolderError(f"{source}: no objects")

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_env(cls, symmetry: Symmetry = "posecnn") -> ObjectLibrary:
        """The library at ``$T6D_MODELS_DIR``, or the stand-ins when the variable is unset."""
        path = os.environ.get(MODELS_ENV_VAR)
        if not path:
            log.info("%s unset: using the primitive stand-ins", MODELS_ENV_VAR)
            return cls.standins(symmetry=symmetry)
        return cls.load(path, symmetry=symmetry)

    @classmethod
    def load(cls, path: str | os.PathLike, symmetry: Symmetry = "posecnn") -> ObjectLibrary:
        """Load layout (a), (b) or (c) (see the module docstring); ``path`` may also be a
        BOP dataset root or a YCB-Video root (folders that contain ``models/``)."""
        if symmetry not in ("posecnn", "bop"):
            raise ValueError(f"symmetry must be 'posecnn' or 'bop', found {symmetry!r}")
        root = Path(path).expanduser()
        if not root.exists():
            raise ModelFolderError(f"models folder {root} does not exist")
        if not root.is_dir():
            raise ModelFolderError(f"models folder {root} is not a folder")
        if not any(root.iterdir()):
            raise ModelFolderError(f"models folder {root} is empty")
        if (root / "manifest.json").is_file():
            objects = _load_manifest(root)
        elif (root / "models_info.json").is_file():
            objects = _load_bop(root)
        elif _ycbv_folders(root):
            objects = _load_ycbv(root)
        elif (root / "models").is_dir():
            return cls.load(root / "models", symmetry=symmetry)
        else:
            raise ModelFolderError(
                f"models folder {root}: found no manifest.json, no models_info.json and no "
                "<name>/textured.obj; expected a BOP models folder, a YCB-Video models folder "
                "or a folder like ../shared/ycb"
            )
        for obj in objects:
            obj.symmetric = obj.symmetric_bop if symmetry == "bop" else obj.symmetric_posecnn
        return cls(objects, source=str(root.resolve()))

    @classmethod
    def standins(cls, symmetry: Symmetry = "posecnn") -> ObjectLibrary:
        """The embedded primitive stand-ins (no files needed)."""
        import trimesh

        objects = []
        for name, kind, size, colour in _STANDINS:
            obj_id = YCBV_NAMES.index(name) + 1
            if kind == "box":
                mesh = trimesh.creation.box(extents=size)
            else:
                mesh = trimesh.creation.cylinder(radius=size[0], height=size[1], sections=48)
            sym_pc, sym_bop = obj_id in POSECNN_SYMMETRIC_IDS, obj_id in BOP_SYMMETRIC_IDS
            objects.append(
                ObjectModel(
                    name=f"standin_{name}", obj_id=obj_id, mesh=mesh,
                    points=sample_model_points(mesh, obj_id), diameter=mesh_diameter(mesh),
                    symmetric=sym_bop if symmetry == "bop" else sym_pc,
                    mass=YCB_MASSES_KG[name], rgba=(*colour, 1.0), is_standin=True,
                    primitive=(kind, *size), symmetric_posecnn=sym_pc, symmetric_bop=sym_bop,
                )
            )
        return cls(objects, source="embedded stand-ins")

    # -- lookup ---------------------------------------------------------------------------
    def __iter__(self) -> Iterator[ObjectModel]:
        return iter(self._objects)

    def __len__(self) -> int:
        return len(self._objects)

    def __contains__(self, key: int | str) -> bool:
        return key in self._by_id or key in self._by_name

    def __getitem__(self, key: int | str) -> ObjectModel:
        return self.by_name(key) if isinstance(key, str) else self.by_id(key)

    @property
    def obj_ids(self) -> list[int]:
        return [o.obj_id for o in self._objects]

    @property
    def names(self) -> list[str]:
        return [o.name for o in self._objects]

    def by_id(self, obj_id: int) -> ObjectModel:
        try:
            return self._by_id[int(obj_id)]
        except KeyError:
            raise KeyError(f"no object with obj_id {obj_id}; available: {self.obj_ids}") from None

    def by_name(self, name: str) -> ObjectModel:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no object named {name!r}; available: {self.names}") from None

    def select(self, text: str) -> list[int]:
        """The obj_ids a command line names: ``"all"``, or comma-separated BOP ids or names
        (``"4,mustard_bottle"``); KeyError for one the library lacks."""
        if text.strip() == "all":
            return self.obj_ids
        return [self[int(o) if o.strip().isdigit() else o.strip()].obj_id for o in text.split(",") if o.strip()]

    def subset(self, obj_ids: Iterable[int]) -> ObjectLibrary:
        return ObjectLibrary([self.by_id(i) for i in obj_ids], source=self.source)

    def __repr__(self) -> str:
        return f"ObjectLibrary({len(self)} objects from {self.source})"


# -- geometry helpers ----------------------------------------------------------------------
def sample_model_points(mesh, seed: int, count: int = NUM_MODEL_POINTS) -> np.ndarray:
    """(count, 3) float64 points [m] sampled uniformly on the surface, reproducibly for ``seed``."""
    import trimesh

    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.ascontiguousarray(points, dtype=np.float64)


def mesh_diameter(mesh) -> float:
    """Largest distance between two vertices [m] (exact: taken over the convex-hull vertices)."""
    from scipy.spatial.distance import pdist

    hull = np.asarray(mesh.convex_hull.vertices)
    return float(pdist(hull).max())


def _load_mesh(path: Path, scale: float = 1.0):
    """Read a mesh file into a ``trimesh.Trimesh`` (geometry only), scaled by ``scale``."""
    import trimesh

    if not path.is_file():
        raise MeshError(f"mesh file {path} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh", skip_materials=True, process=False)
    except Exception as e:  # trimesh raises many types for garbage input
        raise MeshError(f"mesh file {path} cannot be read: {type(e).__name__}: {e}") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise MeshError(f"mesh file {path} has no triangles (expected a triangle mesh)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"mesh file {path} has non-finite vertex coordinates")
    if scale != 1.0:
        mesh.apply_scale(scale)
    if float(np.ptp(mesh.vertices, axis=0).min()) <= 0.0:
        raise MeshError(f"mesh file {path} is flat (zero extent along one axis)")
    return mesh


def _read_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise ModelFolderError(f"{path} is not valid JSON: {e}") from e
    except OSError as e:
        raise ModelFolderError(f"{path} cannot be read: {e}") from e


def _make(name: str, obj_id: int, mesh, diameter: float | None, sym_bop: bool | None, **kw) -> ObjectModel:
    sym_pc = obj_id in POSECNN_SYMMETRIC_IDS
    sym_bop = (obj_id in BOP_SYMMETRIC_IDS) if sym_bop is None else sym_bop
    base = name.removeprefix("standin_")
    return ObjectModel(
        name=name, obj_id=obj_id, mesh=mesh, points=sample_model_points(mesh, obj_id),
        diameter=float(diameter) if diameter else mesh_diameter(mesh), symmetric=sym_pc,
        mass=YCB_MASSES_KG.get(base, _DEFAULT_MASS_KG), symmetric_posecnn=sym_pc,
        symmetric_bop=sym_bop, **kw,
    )


def _ycbv_folders(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.glob("*/textured.obj"))


def _texture_of(folder: Path) -> Path | None:
    png = folder / "texture_map.png"
    return png if png.is_file() else None


def _load_ycbv(root: Path) -> list[ObjectModel]:
    """Layout (b): ``<name>/textured.obj`` in metres; ids from the BOP ycbv order."""
    objects = []
    for folder in _ycbv_folders(root):
        if folder.name not in YCBV_NAMES:
            raise ModelFolderError(
                f"{folder / 'textured.obj'}: unknown YCB-Video object {folder.name!r}; "
                f"expected one of {list(YCBV_NAMES)}"
            )
        mesh_path = folder / "textured.obj"
        objects.append(
            _make(folder.name, YCBV_NAMES.index(folder.name) + 1, _load_mesh(mesh_path), None, None,
                  mesh_path=mesh_path, texture_path=_texture_of(folder))
        )
    return objects


def _load_manifest(root: Path) -> list[ObjectModel]:
    """Layout (c): ``manifest.json`` lists the objects, their files, diameters and symmetry."""
    manifest_path = root / "manifest.json"
    manifest = _read_json(manifest_path)
    entries = manifest.get("objects") if isinstance(manifest, dict) else None
    if not isinstance(entries, list) or not entries:
        raise ModelFolderError(f"{manifest_path}: expected a non-empty 'objects' list")
    objects = []
    for i, entry in enumerate(entries):
        try:
            name = str(entry["name"])
            obj_id = int(entry["bop_obj_id"])
            mesh_rel = entry["files"]["mesh"]
        except (KeyError, TypeError, ValueError) as e:
            raise ModelFolderError(
                f"{manifest_path}: objects[{i}] lacks a valid {e} (needs name, bop_obj_id, files.mesh)"
            ) from e
        if not 1 <= obj_id <= 10**6:
            raise ModelFolderError(f"{manifest_path}: objects[{i}] has bop_obj_id {obj_id}, expected >= 1")
        mesh_path = root / mesh_rel
        if not mesh_path.is_file():
            raise MeshError(f"mesh file {mesh_path} (listed in {manifest_path}) does not exist")
        texture_rel = (entry.get("files") or {}).get("texture")
        texture_path = root / texture_rel if texture_rel else None
        if texture_path is not None and not texture_path.is_file():
            raise MeshError(f"texture file {texture_path} (listed in {manifest_path}) does not exist")
        diameter = entry.get("diameter_m")
        obj = _make(name, obj_id, _load_mesh(mesh_path), diameter, None,
                    mesh_path=mesh_path, texture_path=texture_path)
        if "symmetric" in entry:
            obj.symmetric_posecnn = bool(entry["symmetric"])
        objects.append(obj)
    return objects


def _load_bop(root: Path) -> list[ObjectModel]:
    """Layout (a): BOP ``models_info.json`` + ``obj_%06d.ply`` in millimetres."""
    info_path = root / "models_info.json"
    info = _read_json(info_path)
    if not isinstance(info, dict) or not info:
        raise ModelFolderError(f"{info_path}: expected a non-empty object {{obj_id: {{diameter, ...}}}}")
    objects = []
    for key, entry in info.items():
        try:
            obj_id = int(key)
            diameter_mm = float(entry["diameter"])
        except (KeyError, TypeError, ValueError) as e:
            raise ModelFolderError(
                f"{info_path}: entry {key!r} needs an integer id and a numeric 'diameter' [mm] ({e})"
            ) from e
        mesh_path = root / f"obj_{obj_id:06d}.ply"
        mesh = _load_mesh(mesh_path, scale=1e-3)  # Convert [mm] to [m].
        # No symmetries_* keys at all (e.g. our own writer): fall back to the known ycbv set.
        keys = ("symmetries_discrete", "symmetries_continuous")
        sym_bop = bool(any(entry.get(k) for k in keys)) if any(k in entry for k in keys) else None
        name = YCBV_NAMES[obj_id - 1] if 1 <= obj_id <= len(YCBV_NAMES) else f"obj_{obj_id:06d}"
        texture = _ply_texture_file(mesh_path)
        textured = dict(zip(("mesh_path", "texture_path"), _mujoco_obj_for_ply(mesh_path, texture))) if texture else {}
        objects.append(_make(name, obj_id, mesh, diameter_mm * 1e-3, sym_bop, **textured))  # [mm] -> [m]
    return objects


def _ply_texture_file(ply_path: Path) -> Path | None:
    """The PNG named by a BOP ply's ``comment TextureFile`` line, if the file has UVs and it exists."""
    with open(ply_path, "rb") as f:
        head = f.read(4096)
    end = head.find(b"end_header")
    lines = head[: end if end >= 0 else len(head)].decode("ascii", errors="replace").splitlines()
    names = [ln.split(None, 2)[2].strip() for ln in lines if ln.startswith("comment TextureFile") and len(ln.split()) > 2]
    has_uv = any(ln.split()[-1] in ("texture_u", "s", "u") for ln in lines if ln.startswith("property"))
    if not names or not has_uv:
        return None
    png = ply_path.parent / names[0]
    if not png.is_file():
        raise MeshError(f"{ply_path} names texture {names[0]!r}, which does not exist in {ply_path.parent}")
    return png


def _mujoco_obj_for_ply(ply_path: Path, texture: Path) -> tuple[Path, Path]:
    """A textured BOP ply (mm) converted once to an OBJ with ``vt`` lines in metres, which
    MuJoCo loads with its texture; kept in the user cache, keyed by the ply's content."""
    import hashlib
    import tempfile

    import trimesh

    from sim.cache import cache_dir

    digest = hashlib.sha256(ply_path.read_bytes()).hexdigest()[:32]
    obj_path = cache_dir("meshes") / digest / "model.obj"
    if not obj_path.is_file():
        textured = trimesh.load(ply_path, process=False)
        textured.apply_scale(1e-3)  # Convert [mm] to [m].
        tmp = Path(tempfile.mkdtemp(dir=obj_path.parent.parent))
        textured.export(tmp / "model.obj")
        try:
            os.replace(tmp, obj_path.parent)
        except OSError:  # another process finished first
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return obj_path, texture
