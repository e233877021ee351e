"""Ground-truth estimators: the oracle, the oracle with isotropic Gaussian noise, and the
oracle with an exact error in chosen components (the structured noise families of the
tolerance study). Poses ``T_cam_obj``, OpenCV camera frame, metres; noise levels are given in
[mm] and [deg] and converted once here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sim.pose import Pose
from sim.units import m_to_mm, mm_to_m
from t6d.detection import Detection
from t6d.estimators.base import Estimator, FrameContext, GroundTruth, check_inputs


class OracleEstimator(Estimator):
    """Returns the ground truth it was given, each with score 1. It reads no image and plans in
    the true scene (``reads_images`` False, ``plans_in_truth`` True). A subclass may override any
    of it (a plug-in built on the oracle), so it reads images and plans from what it sees unless
    it declares otherwise in its own class body, as the noisy oracles do.

    Args:
        ground_truth: optional zero-argument callable returning the current frame's true
            detections; otherwise :meth:`set_ground_truth` must be called before each estimate.
    """

    uses_ground_truth = True
    reads_images = False
    plans_in_truth = True

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        for flag, default in (("reads_images", True), ("plans_in_truth", False)):
            if flag not in cls.__dict__:
                setattr(cls, flag, default)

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
        check_inputs(rgb, depth, K)
        return [Detection(d.obj_id, 1.0, d.T_cam_obj, d.box_xyxy) for d in self._truth()]


def random_rotation_perturbation(rng: np.random.Generator, sigma_rad: float) -> np.ndarray:
    """(3, 3) rotation exp([w]x) with w ~ N(0, sigma^2 I) (axis-angle, [rad] per component)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rng.normal(0.0, sigma_rad, 3)).as_matrix()


# z_0 of the closed loop's depth-scaled noise [m]: the benchmark's mean scene-camera distance, the
# middle of sim.camera.ViewpointConfig's 0.75-1.1 m (tests/test_closed_loop.py checks the two agree).
NOISE_REFERENCE_DEPTH = 0.925


class NoisyOracleEstimator(OracleEstimator):
    """Ground truth plus controlled noise, seeded. The sigmas are those at depth
    ``NOISE_REFERENCE_DEPTH`` in a closed loop (``depth_scale``), everywhere in an open one.

    The noisy pose is ``R = exp([w]x) R_gt`` (w ~ N(0, sigma_r^2 I) in the camera frame, so the
    rotation error is ~ sigma_r sqrt(3) on average) and ``t = t_gt + e``, e ~ N(0, sigma_t^2 I).

    Args:
        translation_sigma_mm: per-axis translation standard deviation [mm].
        rotation_sigma_deg: per-axis rotation-vector standard deviation [deg].
        seed: seed of the noise (``reset(seed)`` reseeds it).
        ground_truth: as for :class:`OracleEstimator`.
    """

    reads_images = False  # the truth it was given, perturbed by its own seeded generator
    plans_in_truth = False  # its neighbours are as noisy as its target: it plans from what is seen

    def __init__(self, translation_sigma_mm: float = 0.0, rotation_sigma_deg: float = 0.0,
                 seed: int | None = None, ground_truth: Callable[[], GroundTruth] | None = None) -> None:
        super().__init__(ground_truth)
        if translation_sigma_mm < 0 or rotation_sigma_deg < 0:
            raise ValueError(f"noise sigmas must be >= 0, found translation {translation_sigma_mm} mm, "
                             f"rotation {rotation_sigma_deg} deg")
        self.translation_sigma = mm_to_m(translation_sigma_mm)
        self.rotation_sigma = np.deg2rad(rotation_sigma_deg)  # Convert [deg] to [rad].
        self.rng = np.random.default_rng(seed)
        self._closed_loop = False

    @property
    def name(self) -> str:
        """What it serves, its level included (``t6d serve``'s banner, a served estimator's
        ``hello``): ``"noisy 10 mm / 2 deg"``; ``"noisy 0 mm / 0 deg"`` is the exact truth."""
        return (f"noisy {float(m_to_mm(self.translation_sigma)):g} mm / "
                f"{float(np.rad2deg(self.rotation_sigma)):g} deg")

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self._closed_loop = False

    def set_frame_context(self, context: FrameContext) -> None:
        """In a closed loop the sigmas scale with the object's depth (``depth_scale``)."""
        self._closed_loop = bool(context.closed_loop)

    def depth_scale(self, z: float) -> float:
        """The sigmas' factor for an object at depth ``z`` [m] in the camera: 1 in an open loop;
        in a closed loop ``z / NOISE_REFERENCE_DEPTH`` (sigma(z) = sigma_0 z / z_0), so a camera
        that comes closer sees better, as real estimators do."""
        return max(float(z), 0.0) / NOISE_REFERENCE_DEPTH if self._closed_loop else 1.0

    def estimate(self, rgb, depth, K) -> list[Detection]:
        out = []
        for d in super().estimate(rgb, depth, K):
            f = self.depth_scale(d.t[2])
            R = random_rotation_perturbation(self.rng, f * self.rotation_sigma) @ d.R
            t = d.t + self.rng.normal(0.0, f * self.translation_sigma, 3)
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

    reads_images = False  # the truth it was given with an exact error of its own
    plans_in_truth = False  # as any estimate short of the truth: from what is seen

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
