"""The depth refiner: it recovers a rendered pose from a perturbed estimate, its box-only
ablation ignores the estimate's pose, it never reads ground truth, ``X+depth`` names build
it, a box without depth or a non-finite estimate passes through unrefined, and a bad start is
registered again from the stable poses and the network's other queries (only a bad one)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.camera import look_at
from sim.collision import CollisionSettings
from sim.pose import Pose
from sim.render import SceneRenderer
from sim.scene import SceneConfig, build_scene
from sim.stable_poses import stable_poses
from t6d.detection import Detection
from t6d.estimators import Estimator, NoisyOracleEstimator, OracleEstimator, make_estimator
from t6d.icp import ModelCloud, icp_point_to_plane
from t6d.metrics import adds, rotation_error_deg
from t6d.estimators.refine_depth import DepthRefiner

OBJECT = "standin_003_cracker_box"  # a box with three distinct extents (60 x 158 x 210 mm)
HULL = CollisionSettings(method="hull")


class StubEstimator(Estimator):
    """Returns fixed detections and records what it is handed."""

    def __init__(self, detections):
        self.detections = list(detections)
        self.ground_truth = []
        self.resets = []
        self.closed = False

    def set_ground_truth(self, ground_truth):
        self.ground_truth.append(ground_truth)

    def reset(self, seed=None):
        self.resets.append(seed)

    def estimate(self, rgb, depth, K):
        return list(self.detections)

    def close(self):
        self.closed = True


def _box_frame(library, raised: float = 0.0):
    """(object, rgb, depth, K, T_cam_obj, box_xyxy): the box in a stable pose, ``raised`` [m] above
    the table, seen from ~0.75 m at ~45 deg elevation, rendered 640x480."""
    obj = library.by_name(OBJECT)
    config = SceneConfig(collision=HULL)
    T_plane_obj = stable_poses(obj, settings=HULL)[0].T_plane_obj
    T_world_obj = Pose(Rotation.from_rotvec([0, 0, 0.7]).as_matrix(),
                       [0.05, -0.03, config.table_top_z + raised]) @ T_plane_obj
    scene = build_scene(library, np.random.default_rng(0), config, obj_ids=[obj.obj_id], poses=[T_world_obj])
    eye = T_world_obj.t + 0.75 * np.array([np.cos(0.8) * np.cos(2.0), np.cos(0.8) * np.sin(2.0), np.sin(0.8)])
    scene.set_camera(look_at(eye, T_world_obj.t))
    with SceneRenderer(scene, shadows=False, full_masks=False) as renderer:
        f = renderer.render()
    (gt,) = f.objects
    x, y, w, h = gt.bbox_visib
    return obj, f.rgb, f.depth, f.K, gt.T_cam_obj, np.array([x, y, x + w, y + h], dtype=np.float64)


@pytest.fixture(scope="module")
def frame(standin_library):
    """The box resting on the table (:func:`_box_frame`)."""
    return _box_frame(standin_library)


def _perturbed(T: Pose, mm: float = 15.0, deg: float = 15.0, seed: int = 0) -> Pose:
    """T turned by ``deg`` about a random axis (camera frame) and moved by ``mm`` in a random direction."""
    rng = np.random.default_rng(seed)
    axis, shift = rng.normal(size=3), rng.normal(size=3)
    R = Rotation.from_rotvec(np.deg2rad(deg) * axis / np.linalg.norm(axis)).as_matrix()
    return Pose(R @ T.R, T.t + 1e-3 * mm * shift / np.linalg.norm(shift))


def _errors(T_est: Pose, T_gt: Pose) -> tuple[float, float]:
    """(rotation error [deg], translation error [mm])."""
    return rotation_error_deg(T_est.R, T_gt.R), 1000 * float(np.linalg.norm(T_est.t - T_gt.t))


@pytest.mark.parametrize("seed", [0, 1])
def test_depth_refiner_recovers_a_rendered_pose_after_a_15mm_15deg_perturbation(standin_library, frame, seed):
    obj, rgb, depth, K, T_gt, box = frame
    start = _perturbed(T_gt, seed=seed)
    assert _errors(start, T_gt)[0] == pytest.approx(15.0) and _errors(start, T_gt)[1] == pytest.approx(15.0)
    refiner = DepthRefiner(StubEstimator([Detection(obj.obj_id, 0.9, start, box)]), standin_library, collision=HULL)
    (out,) = refiner.estimate(rgb, depth, K)
    rot_deg, trans_mm = _errors(out.T_cam_obj, T_gt)
    assert rot_deg < 5.0 and trans_mm < 5.0, f"refined error {rot_deg:.2f} deg, {trans_mm:.2f} mm"
    assert out.score == 0.9 and out.obj_id == obj.obj_id and out.box_xyxy is box


def test_box_only_ablation_ignores_the_estimate_pose(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    outs = []
    for T_in in (Pose(np.eye(3), [0.0, 0.0, 5.0]), Pose(Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix(), [1.0, 1.0, 1.0])):
        est = make_estimator(StubEstimator([Detection(obj.obj_id, 1.0, T_in, box)]))
        (out,) = DepthRefiner(est, standin_library, use_estimate_pose=False, collision=HULL).estimate(rgb, depth, K)
        outs.append(out)
    np.testing.assert_allclose(outs[0].T_cam_obj.as_matrix(), outs[1].T_cam_obj.as_matrix(), atol=1e-9)
    # From depth alone a box is known up to its half turns: score with ADD-S.
    err = adds(outs[0].R, outs[0].t, T_gt.R, T_gt.t, obj.points)
    assert err < 0.005, f"box-only ADD-S {1000 * err:.2f} mm"


def test_refiner_never_reads_ground_truth_it_only_forwards_it(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    stub = StubEstimator([Detection(obj.obj_id, 1.0, _perturbed(T_gt, seed=3), box)])
    refiner = DepthRefiner(stub, standin_library, collision=HULL)
    garbage = [Detection(obj.obj_id, 1.0, Pose(np.eye(3), [9.0, 9.0, 9.0]), np.array([0.0, 0.0, 1.0, 1.0]))]
    refiner.set_ground_truth(garbage)
    refiner.reset(5)
    (out,) = refiner.estimate(rgb, depth, K)
    assert stub.ground_truth == [garbage] and stub.resets == [5]
    assert all(v is not garbage for v in vars(refiner).values())
    rot_deg, trans_mm = _errors(out.T_cam_obj, T_gt)
    assert rot_deg < 5.0 and trans_mm < 5.0
    assert refiner.uses_ground_truth is False
    refiner.close()
    assert stub.closed


def test_refiner_takes_the_uses_ground_truth_flag_of_its_inner_estimator(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    refiner = DepthRefiner(OracleEstimator(), standin_library, collision=HULL)
    assert refiner.uses_ground_truth is True
    refiner.set_ground_truth([Detection(obj.obj_id, 1.0, _perturbed(T_gt, seed=4), box)])  # reaches the oracle
    (out,) = refiner.estimate(rgb, depth, K)
    assert max(_errors(out.T_cam_obj, T_gt)) < 5.0


def test_plus_depth_names_wrap_the_named_estimator(standin_library):
    r = make_estimator("noisy+depth", library=standin_library, translation_sigma_mm=5.0, seed=1)
    assert isinstance(r, DepthRefiner) and r.use_estimate_pose
    assert isinstance(r.inner, NoisyOracleEstimator) and r.inner.translation_sigma == pytest.approx(0.005)
    assert r.uses_ground_truth is True
    box = make_estimator("oracle+depth_box", library=standin_library)
    assert isinstance(box, DepthRefiner) and not box.use_estimate_pose and type(box.inner) is OracleEstimator
    assert type(make_estimator("oracle", library=standin_library)) is OracleEstimator
    with pytest.raises(ValueError, match="library"):
        make_estimator("oracle+depth")
    for bad in ("bogus+depth", "+depth", "oracle+dept"):
        with pytest.raises(ValueError, match="unknown estimator"):
            make_estimator(bad, library=standin_library)


def test_a_box_without_valid_depth_returns_the_unrefined_detection(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    holed = depth.copy()
    x0, y0, x1, y1 = box.astype(int)
    holed[y0:y1, x0:x1] = 0.0  # no reading anywhere in the box
    dets = [Detection(obj.obj_id, 1.0, _perturbed(T_gt), box),
            Detection(obj.obj_id, 1.0, _perturbed(T_gt), np.array([5.0, 5.0, 5.0, 5.0]))]  # empty box
    for use_pose in (True, False):
        out = DepthRefiner(StubEstimator(dets), standin_library, use_estimate_pose=use_pose,
                           collision=HULL).estimate(rgb, holed, K)
        assert [o is d for o, d in zip(out, dets)] == [True, True]
    # No depth image at all: everything passes through.
    assert DepthRefiner(StubEstimator(dets), standin_library).estimate(rgb, None, K) == dets


def test_a_non_finite_estimate_does_not_crash(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    nan_pose = Pose(np.full((3, 3), np.nan), [np.nan, np.inf, 0.5])
    dets = [Detection(obj.obj_id, 1.0, nan_pose, box), Detection(obj.obj_id, 1.0, nan_pose, None)]
    (a, b) = DepthRefiner(StubEstimator(dets), standin_library, collision=HULL).estimate(rgb, depth, K)
    assert a is dets[0] and b is dets[1]  # pose mode: nothing to start from, returned as is
    # The box-only ablation does not need the pose: it still refines the boxed detection.
    (a, b) = DepthRefiner(StubEstimator(dets), standin_library, use_estimate_pose=False,
                          collision=HULL).estimate(rgb, depth, K)
    assert adds(a.R, a.t, T_gt.R, T_gt.t, obj.points) < 0.005 and b is dets[1]


def test_batched_icp_equals_icp_run_one_hypothesis_at_a_time(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    model = ModelCloud(obj.mesh, count=2000, seed=0)
    scene = T_gt.transform_points(model.points[::7]) + np.random.default_rng(0).normal(0, 0.002, (286, 3))
    hyps = np.stack([_perturbed(T_gt, 10, 10, seed=s).as_matrix() for s in range(3)])
    together = icp_point_to_plane(scene, model, hyps, max_dist=0.03, iterations=10)
    alone = np.concatenate([icp_point_to_plane(scene, model, h[None], max_dist=0.03, iterations=10) for h in hyps])
    np.testing.assert_allclose(together, alone, atol=1e-9)


def test_only_each_objects_most_confident_detection_is_refined(standin_library, frame):
    obj, rgb, depth, K, T_gt, box = frame
    start = _perturbed(T_gt, seed=3)
    dup_low, best, dup_mid = (Detection(obj.obj_id, s, start, box) for s in (0.2, 0.9, 0.5))
    out = DepthRefiner(StubEstimator([dup_low, best, dup_mid]), standin_library, collision=HULL).estimate(rgb, depth, K)
    assert out[0] is dup_low and out[2] is dup_mid  # duplicates pass unchanged
    assert max(_errors(out[1].T_cam_obj, T_gt)) < 5.0 and out[1].score == 0.9


@pytest.fixture(scope="module")
def raised_frame(standin_library):
    """The box of ``frame`` 6 cm above the table (as on a neighbour in a pile, out of reach of the
    first pass's starts, which stand it on the plane)."""
    return _box_frame(standin_library, raised=0.06)


def _refined(library, frame, detections, **config):
    from t6d.estimators.refine_depth import RefineConfig

    obj, rgb, depth, K, T_gt, box = frame
    refiner = DepthRefiner(StubEstimator(detections), library, config=RefineConfig(**config), collision=HULL)
    return refiner, refiner.estimate(rgb, depth, K)


def test_a_bad_start_restarts_from_the_stable_poses_and_the_other_queries(standin_library, raised_frame, monkeypatch):
    """A first pass that ends on the wrong face (forced: its starts are the estimate's alone) fits
    the depth poorly; the restart's stable poses find the pose, and so does the network's other
    query when there are no stable poses."""
    from t6d.estimators.refine_depth import _pose_starts

    obj, rgb, depth, K, T_gt, box = raised_frame
    monkeypatch.setattr(DepthRefiner, "_hypotheses", lambda self, det, scene, plane, poses, half, centre:
                        np.array(_pose_starts(det, scene.mean(axis=0), half, centre)))
    bad = Detection(obj.obj_id, 0.9, _perturbed(T_gt, mm=40.0, deg=90.0, seed=0), box)
    _, (first,) = _refined(standin_library, raised_frame, [bad], restarts=False)
    assert not ADDS_OK(first, T_gt, obj)  # the first pass alone ends ~90 deg off (else no test)
    _, (out,) = _refined(standin_library, raised_frame, [bad])
    assert ADDS_OK(out, T_gt, obj)
    model = DepthRefiner._model
    monkeypatch.setattr(DepthRefiner, "_model", lambda self, i: model(self, i)[:1] + ([],) + model(self, i)[2:])
    _, (no_poses,) = _refined(standin_library, raised_frame, [bad])
    good = Detection(obj.obj_id, 0.4, _perturbed(T_gt, seed=6), box)
    _, (with_other, passed) = _refined(standin_library, raised_frame, [bad, good])
    assert not ADDS_OK(no_poses, T_gt, obj) and ADDS_OK(with_other, T_gt, obj)
    assert passed is good  # the other query itself passes unchanged


def ADDS_OK(det, T_gt, obj, mm: float = 5.0) -> bool:
    """ADD-S within ``mm``: the box's half turns explain the depth equally."""
    return adds(det.R, det.t, T_gt.R, T_gt.t, obj.points) < mm / 1000


def test_a_good_first_fit_is_not_restarted(standin_library, frame, monkeypatch):
    calls = []
    original = DepthRefiner._restart_hypotheses
    monkeypatch.setattr(DepthRefiner, "_restart_hypotheses", lambda self, *a: calls.append(1) or original(self, *a))
    obj, rgb, depth, K, T_gt, box = frame
    _, (out,) = _refined(standin_library, frame, [Detection(obj.obj_id, 0.9, _perturbed(T_gt, seed=0), box)])
    assert max(_errors(out.T_cam_obj, T_gt)) < 5.0 and not calls
