"""ADD-S with a KD-tree (``t6d.metrics.adds``) against the brute-force all-pairs baseline
(``t6d.metrics.adds_bruteforce``) on 1,500-point models.

Both must give the same values (asserted with ``np.allclose``); the script prints the time per
ADD-S evaluation of each and their ratio. Models are synthetic by default (a box, a cylinder and
a noisy blob, 1,500 surface points each, about YCB size); ``--models-dir`` takes the vertices of
``*/textured.obj`` under a YCB folder instead (metres), subsampled to ``--points``.

    python perf/metrics.py
    python perf/metrics.py --models-dir ../shared/ycb
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout, uninstalled
from t6d.metrics import adds, adds_bruteforce  # noqa: E402


def synthetic_models(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Three (n, 3) point sets [m]: box surface, cylinder surface, Gaussian blob."""
    half = np.array([0.08, 0.05, 0.10])  # [m] half extents of a cracker-box-like box
    box = rng.uniform(-half, half, size=(n, 3))
    axis = rng.integers(0, 3, size=n)
    box[np.arange(n), axis] = np.sign(rng.uniform(-1, 1, size=n)) * half[axis]  # onto a face
    a = rng.uniform(0, 2 * np.pi, n)
    cyl = np.stack([0.05 * np.cos(a), 0.05 * np.sin(a), rng.uniform(-0.07, 0.07, n)], 1)
    blob = rng.normal(scale=0.03, size=(n, 3))
    return {"box": box, "cylinder": cyl, "blob": blob}


def obj_vertices(path: Path) -> np.ndarray:
    """The ``v x y z`` lines of a Wavefront OBJ as (V, 3)."""
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.asarray(rows, dtype=np.float64)


def ycb_models(models_dir: Path, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    models = {}
    for obj in sorted(models_dir.glob("*/textured.obj")):
        v = obj_vertices(obj)
        models[obj.parent.name] = v[rng.choice(len(v), size=min(n, len(v)), replace=False)]
    if not models:
        raise SystemExit(f"no */textured.obj under {models_dir}")
    return models


def random_pose_pairs(k: int, rng: np.random.Generator):
    """k (R_est, t_est, R_gt, t_gt): ground truth in front of the camera, estimate perturbed by
    about 10 deg and 1 cm, the range the AUC integrates over."""
    pairs = []
    for _ in range(k):
        R_gt = Rotation.random(random_state=rng).as_matrix()
        t_gt = np.array([0.0, 0.0, 0.8]) + rng.normal(scale=0.1, size=3)  # [m]
        dR = Rotation.from_rotvec(rng.normal(scale=np.radians(10), size=3)).as_matrix()
        pairs.append((dR @ R_gt, t_gt + rng.normal(scale=0.01, size=3), R_gt, t_gt))
    return pairs


def time_per_call(fn, pairs, pts, repeats: int) -> tuple[float, np.ndarray]:
    """Best-of-``repeats`` mean seconds per call over ``pairs``, and the values."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        values = np.array([fn(*pose, pts) for pose in pairs])
        best = min(best, (time.perf_counter() - start) / len(pairs))
    return best, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1500, help="model points per object")
    parser.add_argument("--pairs", type=int, default=20, help="pose pairs per model")
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats (best kept)")
    parser.add_argument("--models-dir", type=Path, default=None, help="YCB folder (*/textured.obj)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    if args.models_dir is None:
        models = synthetic_models(args.points, rng)
    else:
        models = ycb_models(args.models_dir, args.points, rng)
    pairs = random_pose_pairs(args.pairs, rng)

    print(f"ADD-S, {args.pairs} pose pairs per model, best of {args.repeats}")
    print(f"{'model':24s} {'points':>6s} {'brute [ms]':>11s} {'kd-tree [ms]':>13s} "
          f"{'ratio':>7s} {'max |diff| [m]':>15s}")
    t_brute_all, t_tree_all = [], []
    for name, pts in models.items():
        t_brute, v_brute = time_per_call(adds_bruteforce, pairs, pts, args.repeats)
        t_tree, v_tree = time_per_call(adds, pairs, pts, args.repeats)
        assert np.allclose(v_tree, v_brute, rtol=1e-9, atol=1e-12), (name, v_tree, v_brute)
        t_brute_all.append(t_brute)
        t_tree_all.append(t_tree)
        print(f"{name:24s} {len(pts):6d} {1e3 * t_brute:11.2f} {1e3 * t_tree:13.2f} "
              f"{t_brute / t_tree:7.1f} {np.abs(v_tree - v_brute).max():15.2e}")
    t_brute, t_tree = float(np.mean(t_brute_all)), float(np.mean(t_tree_all))
    print(f"{'mean':24s} {'':6s} {1e3 * t_brute:11.2f} {1e3 * t_tree:13.2f} "
          f"{t_brute / t_tree:7.1f}")
    print(f"KD-tree ADD-S is {t_brute / t_tree:.1f}x faster than brute force; values allclose.")


if __name__ == "__main__":
    main()
