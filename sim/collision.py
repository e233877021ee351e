"""Collision geometry: a convex decomposition per object (coacd) or a single convex hull,
computed once and cached on disk keyed by the mesh's hash and the settings.

All vertices are in the object's model frame, in metres. The cache lives in
``sim.cache.cache_dir("collision")`` (``$T6D_CACHE_DIR`` overrides), never in the repository.

Why the defaults: a probe on 2 cores decomposed all 21 YCB-Video objects in ~2 min with
decimation to ~4k faces, threshold 0.1, mcts_iterations 50, mcts_nodes 10, mcts_max_depth 2,
max_convex_hull 16 (0 failures); coacd's defaults at threshold 0.05 took > 20 min.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from sim.cache import cache_dir
from sim.errors import MeshError

log = logging.getLogger(__name__)

ConvexPart = tuple[np.ndarray, np.ndarray]  # (vertices (V, 3) float64 [m], faces (F, 3) int32)


@dataclass(frozen=True)
class CollisionSettings:
    """How collision geometry is made.

    method: ``"auto"`` (one hull when the object is close to convex, else coacd),
        ``"coacd"`` (always decompose) or ``"hull"`` (always one convex hull).
    convex_ratio: ``"auto"`` takes the hull when volume(mesh) / volume(hull) >= this.
    target_faces: decimate to about this many faces before coacd.
    The rest are coacd's parameters.
    """

    method: Literal["auto", "coacd", "hull"] = "auto"
    # 0.83 separates the can- and box-like objects (0.84-0.98) from the pitcher, bowl, mug,
    # drill, scissors, clamps and banana (0.05-0.82) on the YCB-Video meshes.
    convex_ratio: float = 0.83
    target_faces: int = 4000
    threshold: float = 0.1
    mcts_iterations: int = 50
    mcts_nodes: int = 10
    mcts_max_depth: int = 2
    max_convex_hull: int = 16
    seed: int = 0

    def coacd_key(self) -> dict:
        d = asdict(self)
        d.pop("method")
        d.pop("convex_ratio")
        return d


def convex_parts(obj, settings: CollisionSettings | None = None) -> list[ConvexPart]:
    """Convex parts of ``obj`` (an :class:`sim.object_model.ObjectModel`) under ``settings``."""
    settings = settings or CollisionSettings()
    mesh = obj.mesh
    if settings.method == "hull" or obj.is_standin:
        return [_hull(mesh.vertices)]
    if settings.method == "auto":
        ratio = convexity(mesh)
        if ratio >= settings.convex_ratio:
            log.debug("%s: volume/hull volume %.3f >= %.2f, one hull", obj.name, ratio, settings.convex_ratio)
            return [_hull(mesh.vertices)]
    elif settings.method != "coacd":
        raise ValueError(f"collision method must be auto, coacd or hull, found {settings.method!r}")
    return decompose_cached(np.asarray(mesh.vertices), np.asarray(mesh.faces), settings, label=obj.name)


def convexity(mesh) -> float:
    """volume(largest watertight component) / volume(convex hull), in (0, 1]; 0 if unknown.

    Several YCB meshes carry tiny zero-volume slivers, so the whole mesh is not watertight;
    the main component is, and its volume is reliable.
    """
    import trimesh

    merged = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    parts = [p for p in merged.split(only_watertight=False) if p.is_watertight]
    if not parts:
        return 0.0
    main = max(parts, key=lambda p: len(p.faces))
    hull_volume = merged.convex_hull.volume
    return float(abs(main.volume) / hull_volume) if hull_volume > 0 else 0.0


def part_volume(part: ConvexPart) -> float:
    """Volume [m^3] of one convex part."""
    import trimesh

    return float(trimesh.Trimesh(part[0], part[1]).convex_hull.volume)


def decompose_cached(vertices: np.ndarray, faces: np.ndarray, settings: CollisionSettings,
                     label: str = "mesh") -> list[ConvexPart]:
    """coacd decomposition of a mesh [m], read from / written to the disk cache."""
    import coacd

    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    digest.update(json.dumps(settings.coacd_key(), sort_keys=True).encode())
    digest.update(getattr(coacd, "__version__", "coacd").encode())
    path = cache_dir("collision") / f"{digest.hexdigest()[:32]}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                n = int(z["n"])
                return [(z[f"v{i}"], z[f"f{i}"]) for i in range(n)]
        except Exception as e:  # a corrupt cache entry is recomputed, not fatal
            log.warning("collision cache %s unreadable (%s); recomputing", path, e)
    parts = _run_coacd(vertices, faces, settings, label)
    arrays = {"n": np.array(len(parts))}
    for i, (v, f) in enumerate(parts):
        arrays[f"v{i}"], arrays[f"f{i}"] = v, f
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")  # np.savez keeps .npz names
    os.close(fd)
    np.savez(tmp, **arrays)
    os.replace(tmp, path)  # atomic: a killed run never leaves a half-written entry
    return parts


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, settings: CollisionSettings,
               label: str) -> list[ConvexPart]:
    import coacd
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    if len(mesh.faces) > settings.target_faces:
        try:
            mesh = mesh.simplify_quadric_decimation(face_count=settings.target_faces)
        except ImportError:
            log.warning("fast_simplification missing: decomposing %s undecimated (slow)", label)
    coacd.set_log_level("error")
    try:
        raw = coacd.run_coacd(
            coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
            threshold=settings.threshold, max_convex_hull=settings.max_convex_hull,
            mcts_iterations=settings.mcts_iterations, mcts_nodes=settings.mcts_nodes,
            mcts_max_depth=settings.mcts_max_depth, seed=settings.seed,
        )
    except Exception as e:
        raise MeshError(f"coacd failed on {label}: {e}") from e
    parts = [_hull(np.asarray(v)) for v, _ in raw if len(v) >= 4]
    if not parts:
        raise MeshError(f"coacd returned no convex parts for {label}")
    log.info("%s: %d convex parts", label, len(parts))
    return parts


def _hull(vertices: np.ndarray) -> ConvexPart:
    import trimesh

    hull = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64)).convex_hull
    return np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int32)
