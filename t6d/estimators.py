"""Pose estimators behind one interface: ``estimate(rgb, depth, K) -> list[Detection]``.

Everything that produces poses -- ground truth, ground truth with controlled noise, the
T6D-Direct network -- is an :class:`Estimator`. Poses are ``T_cam_obj`` in the OpenCV camera
frame (x right, y down, z forward), metres; ``Detection.R`` / ``.t`` give the (R, t) pair.

Ground truth reaches the oracles through an explicit call, never through an import of the
simulator: whoever renders the image (an environment, a dataset reader) calls
``estimator.set_ground_truth(detections)`` with the frame's true poses before ``estimate``,
or hands the oracle a zero-argument callable at construction that returns them. Every
estimator accepts ``set_ground_truth`` (learned ones ignore it; ``uses_ground_truth`` says
which do), so callers need no type tests. ``reset(seed)`` reseeds the random ones; an
environment calls it from its own ``reset(seed=...)`` so that episodes are reproducible.

A name followed by ``+depth`` (``make_estimator("t6d+depth", library=...)``) wraps that
estimator in :class:`t6d.refine_depth.DepthRefiner`, which registers the object models to the
depth image; ``+depth_box`` is its ablation that keeps only the inner boxes and classes.

Estimators from outside (issue #12): a plug-in ``package.module:factory`` or a name registered
under the entry-point group :data:`t6d.plugins.ENTRY_POINT_GROUP` (:mod:`t6d.plugins`), a
replayed BOP results CSV ``bop:PATH`` (:mod:`t6d.bop_replay`), a served estimator
``remote:tcp://HOST:PORT`` (:mod:`t6d.remote`).

This module imports no simulator and no robot code (``t6d`` never imports ``envs``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np

from sim.bop import mm_to_m
from sim.pose import Pose
from t6d.detection import Detection

GroundTruth = Sequence[Detection]


def _check_inputs(rgb: np.ndarray, depth: np.ndarray | None, K: np.ndarray) -> None:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be an (H, W, 3) image, found shape {rgb.shape}")
    if depth is not None and np.asarray(depth).shape != rgb.shape[:2]:
        raise ValueError(f"depth must be (H, W) = {rgb.shape[:2]}, found {np.asarray(depth).shape}")
    if np.asarray(K).shape != (3, 3):
        raise ValueError(f"K must be (3, 3), found {np.asarray(K).shape}")


class Estimator:
    """Base class. Subclasses implement :meth:`estimate`."""

    uses_ground_truth: bool = False
    # The time the estimator reports for its last frame [s] (a replayed CSV's time column), or None.
    reported_time: float | None = None

    def reset(self, seed: int | None = None) -> None:
        """Reseed any randomness (called once per episode)."""

    def set_ground_truth(self, ground_truth: GroundTruth) -> None:
        """The true detections of the image about to be estimated (ignored by default)."""

    def set_reference_grasp(self, obj_id: int, T_obj_grasp: Pose | None) -> None:
        """The grasp the harness plans from ``obj_id``'s *true* pose, in that object's frame
        (pinch frame: x = closing axis, z = approach axis, origin between the pads; None when
        no grasp is feasible). Ignored by default: only ground-truth estimators are given it
        (the task env calls it when ``uses_ground_truth``), and only
        :class:`StructuredNoiseEstimator`'s grasp-axis families read it."""

    def set_frame_id(self, scene_id: int, im_id: int) -> None:
        """The BOP ids of the images about to be estimated (ignored by default; a replay of a
        results CSV, :class:`t6d.bop_replay.BopReplayEstimator`, looks its poses up by them).
        The benchmark calls it once per episode with scene_id = obj_id, im_id = seed."""

    def estimate(self, rgb: np.ndarray, depth: np.ndarray | None, K: np.ndarray) -> list[Detection]:
        """Detections in one image.

        Args:
            rgb: (H, W, 3) uint8 image.
            depth: (H, W) float32 depth [m] along the optical axis, or None.
            K: (3, 3) float64 intrinsics [px].
        Returns:
            One Detection per object found, most confident first.
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release resources (models, threads)."""


class OracleEstimator(Estimator):
    """Returns the ground truth it was given, each with score 1.

    Args:
        ground_truth: optional zero-argument callable returning the current frame's true
            detections; otherwise :meth:`set_ground_truth` must be called before each estimate.
    """

    uses_ground_truth = True

    def __init__(self, ground_truth: Callable[[], GroundTruth] | None = None) -> None:
        self._source = ground_truth
        self._gt: list[Detection] | None = None

    def set_ground_truth(self, ground_truth: GroundTruth) -> None:
        self._gt = list(ground_truth)

    def _truth(self) -> list[Detection]:
        if self._source is not None:
            return list(self._source())
        if self._gt is None:
            raise RuntimeError(f"{type(self).__name__}: no ground truth; call set_ground_truth(detections) "
                               "before estimate(), or construct it with ground_truth=callable")
        return self._gt

    def estimate(self, rgb, depth, K) -> list[Detection]:
        _check_inputs(rgb, depth, K)
        return [Detection(d.obj_id, 1.0, d.T_cam_obj, d.box_xyxy) for d in self._truth()]


def random_rotation_perturbation(rng: np.random.Generator, sigma_rad: float) -> np.ndarray:
    """(3, 3) rotation exp([w]x) with w ~ N(0, sigma^2 I) (axis-angle, [rad] per component)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rng.normal(0.0, sigma_rad, 3)).as_matrix()


class NoisyOracleEstimator(OracleEstimator):
    """Ground truth plus controlled noise, seeded.

    The noisy pose is ``R = exp([w]x) R_gt`` (w ~ N(0, sigma_r^2 I) in the camera frame, so the
    rotation error is ~ sigma_r sqrt(3) on average) and ``t = t_gt + e``, e ~ N(0, sigma_t^2 I).

    Args:
        translation_sigma_mm: per-axis translation standard deviation [mm].
        rotation_sigma_deg: per-axis rotation-vector standard deviation [deg].
        seed: seed of the noise (``reset(seed)`` reseeds it).
        ground_truth: as for :class:`OracleEstimator`.
    """

    def __init__(self, translation_sigma_mm: float = 0.0, rotation_sigma_deg: float = 0.0,
                 seed: int | None = None, ground_truth: Callable[[], GroundTruth] | None = None) -> None:
        super().__init__(ground_truth)
        if translation_sigma_mm < 0 or rotation_sigma_deg < 0:
            raise ValueError(f"noise sigmas must be >= 0, found translation {translation_sigma_mm} mm, "
                             f"rotation {rotation_sigma_deg} deg")
        self.translation_sigma = translation_sigma_mm * 1e-3  # Convert [mm] to [m].
        self.rotation_sigma = np.deg2rad(rotation_sigma_deg)  # Convert [deg] to [rad].
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def estimate(self, rgb, depth, K) -> list[Detection]:
        out = []
        for d in super().estimate(rgb, depth, K):
            R = random_rotation_perturbation(self.rng, self.rotation_sigma) @ d.R
            t = d.t + self.rng.normal(0.0, self.translation_sigma, 3)
            out.append(Detection(d.obj_id, d.score, Pose(R, t), d.box_xyxy))
        return out


# Structured noise families (issue #13): what each perturbs, and its unit.
TRANSLATION_FAMILIES = ("ray", "lateral")
MODEL_AXIS_FAMILIES = {"rot_x": 0, "rot_y": 1, "rot_z": 2}  # family -> object-frame axis
GRASP_AXIS_FAMILIES = {"rot_close": 0, "rot_approach": 2}  # family -> pinch-frame axis (x closing, z approach)
NOISE_FAMILIES = TRANSLATION_FAMILIES + tuple(MODEL_AXIS_FAMILIES) + tuple(GRASP_AXIS_FAMILIES)


def parse_noise_family(family: str) -> tuple[str, ...]:
    """``"ray+rot_close"`` -> ``("ray", "rot_close")``: the parts of a structured noise family
    (each of :data:`NOISE_FAMILIES`, at most once), or a ``ValueError`` naming the bad part."""
    parts = tuple(p.strip() for p in str(family).split("+"))
    bad = [p for p in parts if p not in NOISE_FAMILIES]
    if bad or not parts:
        raise ValueError(f"unknown noise family {bad[0] if bad else family!r} in {family!r}; valid: "
                         f"{', '.join(NOISE_FAMILIES)}, or several joined by '+' (e.g. 'ray+rot_close')")
    if len(set(parts)) != len(parts):
        raise ValueError(f"noise family {family!r} names a part twice")
    return parts


def noise_family_unit(family: str) -> str:
    """``"mm"`` for translation families, ``"deg"`` for rotation ones, ``""`` for mixtures."""
    units = {"mm" if p in TRANSLATION_FAMILIES else "deg" for p in parse_noise_family(family)}
    return units.pop() if len(units) == 1 else ""


def _axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(axis, dtype=np.float64) * angle_rad).as_matrix()


class StructuredNoiseEstimator(OracleEstimator):
    """Ground truth plus an error of exactly ``level`` in chosen components, seeded.

    Unlike :class:`NoisyOracleEstimator` (Gaussian on every axis at once) each part of
    ``family`` puts an error of exactly its size in one component, with a random sign (a
    random direction for ``lateral``), so that success can be read against the error itself:

    - ``ray``: translation by +-``level`` mm along the camera ray through the true origin
      (``t6d.metrics.translation_error_split``'s ``along``; the lateral error stays 0);
    - ``lateral``: translation by ``level`` mm across that ray, in a uniform direction;
    - ``rot_x`` / ``rot_y`` / ``rot_z``: a turn of +-``level`` deg about the object's model axis
      through its origin, ``R = R_gt exp(+-level [e_i]x)``;
    - ``rot_close`` / ``rot_approach``: a turn of +-``level`` deg about the closing (x) /
      approach (z) axis of the grasp planned from the true pose, through the grasp centre
      (:meth:`set_reference_grasp`, given by the task env); a target without one is an error.

    Parts combine with ``+`` (``"ray+rot_close"``), each at the same ``level`` (mm or deg by
    its unit): rotations first, in the order named, then translations. Detections of objects
    other than those with a reference grasp are left exact by the grasp-axis parts.

    Args:
        family: see above (:func:`parse_noise_family`).
        level: the error's size [mm or deg], >= 0.
        seed: seed of the signs and directions (``reset(seed)`` reseeds it).
        ground_truth: as for :class:`OracleEstimator`.
    """

    def __init__(self, family: str = "ray", level: float = 0.0, seed: int | None = None,
                 ground_truth: Callable[[], GroundTruth] | None = None) -> None:
        super().__init__(ground_truth)
        self.parts = parse_noise_family(family)
        if not np.isfinite(level) or level < 0:
            raise ValueError(f"noise level must be finite and >= 0, found {level}")
        self.family, self.level = "+".join(self.parts), float(level)
        self.rng = np.random.default_rng(seed)
        self._grasps: dict[int, Pose | None] = {}

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self._grasps = {}

    def set_reference_grasp(self, obj_id: int, T_obj_grasp: Pose | None) -> None:
        self._grasps[int(obj_id)] = T_obj_grasp

    def _perturb(self, d: Detection) -> Pose:
        R, t = d.R.copy(), d.t.copy()
        for part in self.parts:  # rotations first
            sign = 1.0 if self.rng.random() < 0.5 else -1.0
            angle = sign * np.deg2rad(self.level)  # Convert [deg] to [rad].
            if part in MODEL_AXIS_FAMILIES:
                R = R @ _axis_angle(np.eye(3)[MODEL_AXIS_FAMILIES[part]], angle)
            elif part in GRASP_AXIS_FAMILIES:
                if int(d.obj_id) not in self._grasps:
                    continue  # not the target: its grasp axes are unknown, left exact
                G = self._grasps[int(d.obj_id)]
                if G is None:
                    raise ValueError(f"noise family {part!r}: object {d.obj_id} has no grasp planned from its true "
                                     "pose, so no grasp axis to turn about")
                Ra = _axis_angle(G.R[:, GRASP_AXIS_FAMILIES[part]], angle)  # object frame
                # x' = Ra (x - p) + p in the object frame, p the grasp centre: the centre stays put.
                t = t + R @ (G.t - Ra @ G.t)
                R = R @ Ra
        u = d.t / np.linalg.norm(d.t)  # the true camera ray
        for part in self.parts:
            if part == "ray":
                sign = 1.0 if self.rng.random() < 0.5 else -1.0
                t = t + sign * float(mm_to_m(self.level)) * u
            elif part == "lateral":
                e1 = np.cross(u, [0.0, 1.0, 0.0]) if abs(u[1]) < 0.9 else np.cross(u, [1.0, 0.0, 0.0])
                e1 /= np.linalg.norm(e1)
                e2 = np.cross(u, e1)
                phi = self.rng.uniform(0.0, 2 * np.pi)
                t = t + float(mm_to_m(self.level)) * (np.cos(phi) * e1 + np.sin(phi) * e2)
        return Pose(R, t)

    def estimate(self, rgb, depth, K) -> list[Detection]:
        return [Detection(d.obj_id, d.score, self._perturb(d), d.box_xyxy) for d in super().estimate(rgb, depth, K)]


class T6DEstimator(Estimator):
    """The T6D-Direct network (any checkpoint of :mod:`t6d.checkpoint`).

    Args:
        model: a checkpoint path or an already built ``T6DDirect``.
        device: torch device.
        score_threshold: detections below this class probability are dropped.
        num_threads: torch intra-op threads (keep it low when a renderer shares the CPU);
            None leaves torch's setting alone.
    """

    def __init__(self, model, device: str = "cpu", score_threshold: float = 0.5,
                 num_threads: int | None = 1) -> None:
        import torch

        from t6d.checkpoint import load_model

        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        if isinstance(model, (str, os.PathLike)):
            model = load_model(model, device=device)
        self.model = model.to(device).eval()
        self.device = device
        self.score_threshold = float(score_threshold)

    def estimate(self, rgb, depth, K) -> list[Detection]:
        import torch

        _check_inputs(rgb, depth, K)
        with torch.inference_mode():
            (dets,) = self.model.predict(np.ascontiguousarray(rgb, dtype=np.uint8), self.score_threshold)
        return list(dets)

    def close(self) -> None:
        self.model = None


REFINE_SUFFIXES = {"+depth": True, "+depth_box": False}  # suffix -> DepthRefiner(use_estimate_pose=...)


def split_refine(name: str) -> tuple[str, str]:
    """``"t6d+depth"`` -> ``("t6d", "depth")``; a name without a refiner suffix -> ``(name, "")``.
    The one parser of estimator names' refiner suffixes (:data:`REFINE_SUFFIXES`)."""
    for suffix in REFINE_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)], suffix[1:]
    return name, ""


def make_estimator(spec: str | Estimator | None, *, library=None, refine_config=None, **kwargs) -> Estimator | None:
    """An estimator from a short name: ``"oracle"``, ``"noisy"`` (kwargs: translation_sigma_mm,
    rotation_sigma_deg, seed) or ``"t6d"`` (kwargs of :class:`T6DEstimator`); an Estimator or
    None passes through.

    A name followed by ``+depth`` (``"t6d+depth"``, ``"noisy+depth"``, ``"oracle+depth"``)
    wraps that estimator, built from ``kwargs``, in a :class:`t6d.refine_depth.DepthRefiner`;
    ``+depth_box`` is its box-only ablation (the inner pose is ignored). Both need
    ``library`` (the ``sim.objects.ObjectLibrary`` of the scene's objects); ``refine_config``
    is an optional ``RefineConfig``. ``library`` is accepted, and unused, for the plain names
    (and not passed to a plug-in's factory, which gets the other ``kwargs``).
    """
    if spec is None or isinstance(spec, Estimator):
        return spec
    base, refine = split_refine(spec)
    if refine:
        if library is None:
            raise ValueError(f"estimator {spec!r} needs library=ObjectLibrary (the object models)")
        from t6d.refine_depth import DepthRefiner

        inner = make_estimator(base, **kwargs)
        return DepthRefiner(inner, library, use_estimate_pose=REFINE_SUFFIXES["+" + refine], config=refine_config)
    if spec.startswith("bop:"):
        from t6d.bop_replay import BopReplayEstimator

        return BopReplayEstimator(spec[len("bop:"):])
    if spec.startswith("remote:"):
        from t6d.remote import RemoteEstimator

        remote_kwargs = {k: kwargs[k] for k in ("timeout",) if k in kwargs}
        return RemoteEstimator(spec[len("remote:"):], **remote_kwargs)
    if spec not in BUILTIN_ESTIMATORS:
        from t6d.plugins import is_plugin_spec, load_plugin, registered_estimators

        if is_plugin_spec(spec) or spec in registered_estimators():
            return load_plugin(spec, **kwargs)
        raise ValueError(f"unknown estimator {spec!r}; valid: {sorted(BUILTIN_ESTIMATORS)}, registered plug-ins "
                         f"{sorted(registered_estimators())}, 'package.module:factory', 'bop:results.csv' or "
                         f"'remote:tcp://HOST:PORT', each optionally followed by one of {sorted(REFINE_SUFFIXES)}")
    return BUILTIN_ESTIMATORS[spec](**kwargs)


BUILTIN_ESTIMATORS: dict[str, type[Estimator]] = {"oracle": OracleEstimator, "noisy": NoisyOracleEstimator,
                                                  "structured": StructuredNoiseEstimator, "t6d": T6DEstimator}


def parse_estimator_args(pairs) -> dict:
    """``["k=v", ...]`` (``--estimator-arg``) -> keyword arguments: a value that reads as a Python
    literal (``3``, ``0.5``, ``True``, ``None``, ``'x'``, ``[1, 2]``) becomes it, any other stays a
    string. Raises ``ValueError`` for an item without ``=`` or with an empty key."""
    import ast

    out = {}
    for pair in pairs:
        key, sep, value = str(pair).partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"an estimator argument is key=value with key an identifier, found {pair!r}")
        try:
            out[key.strip()] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key.strip()] = value
    return out
