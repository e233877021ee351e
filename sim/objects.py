"""The object library: the 21 YCB-Video objects (or primitive stand-ins) with their meshes,
model points, diameters, symmetry flags, masses and textures (each a
:class:`sim.object_model.ObjectModel`).

Frames and units: every mesh and point is in the **YCB-Video model frame**, in **metres**.
:meth:`ObjectLibrary.load` reads the three layouts of :mod:`sim.model_folders` (a BOP models
folder in mm, a YCB-Video models folder, a folder like ``../shared/ycb`` with a manifest).

:meth:`ObjectLibrary.from_env` reads ``$T6D_MODELS_DIR``; when it is unset it returns the
embedded primitive stand-ins (boxes and cylinders with YCB-like sizes, names ``standin_*``).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Literal


from sim.errors import ModelFolderError
from sim.model_folders import load_bop_folder, load_manifest_folder, load_ycbv_folder, ycbv_folders
from sim.object_model import YCB_MASSES_KG, ObjectModel, mesh_diameter, sample_model_points
from sim.ycbv import BOP_SYMMETRIC_IDS, POSECNN_SYMMETRIC_IDS, YCBV_NAMES

log = logging.getLogger(__name__)

MODELS_ENV_VAR = "T6D_MODELS_DIR"
NUM_MODEL_POINTS = 1500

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
            objects = load_manifest_folder(root)
        elif (root / "models_info.json").is_file():
            objects = load_bop_folder(root)
        elif ycbv_folders(root):
            objects = load_ycbv_folder(root)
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


