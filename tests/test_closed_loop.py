"""Closed loops (#20): the wrist camera, a moving target, latency in sim time, the filter, the
records of `t6d bench --loop closed`, and the one-line answers to bad input."""

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401  (registers)
from envs.closed_loop import ClosedLoop, ConstantVelocityFilter, LoopConfig
from envs.errors import EnvConfigError
from envs.motion import TargetMotion
from sim.pose import Pose

from bench_cli import bench_main, run_bench

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
SOUP = 4  # the stand-in tomato soup can: the scripted grasp lifts it


def _env(standin_library, fast_world, loop=None, motion="none", estimator="oracle", **kw):
    world = dataclasses.replace(fast_world, gripper="builtin", motion=TargetMotion.parse(motion))
    return gym.make("t6d/YCBGraspTask-v2", library=standin_library, target_obj_ids=[SOUP], estimator=estimator,
                    config=world, loop=loop, observe_images=False, **kw)


def _episode(env, seed=0):
    env.reset(seed=seed)
    return env.step(0)[4]


# -- the wrist camera --------------------------------------------------------------------
@pytest.mark.parametrize("size", ["320x240", "640x480"])
def test_the_wrist_camera_sees_a_known_point_where_its_pose_and_intrinsics_put_it(standin_library, fast_world, size):
    from envs.robots.wrist_camera import wrist_intrinsics, wrist_mount

    intr = wrist_intrinsics(size)
    tol = 3 if size == "640x480" else 2  # [px]

    env = _env(standin_library, fast_world)
    env.reset(seed=0)
    w = env.unwrapped.world
    T_world_obj = w.scene.T_world_obj(w.target_k)
    # the hand at the start of an approach from above, 15 cm over the can's centre
    top = T_world_obj.t + np.array([0.0, 0.0, 0.15])
    w.handles.teleport(w.scene.model, w.scene.data, Pose(np.diag([1.0, -1.0, -1.0]), top))
    before = w.scene.T_world_cam
    frame = w.render_wrist(images=True, size=size)
    assert frame.rgb.shape == (intr.height, intr.width, 3)
    T_expected = w.handles.T_world_grasp(w.scene.data) @ wrist_mount("2f85")
    assert np.allclose(frame.T_world_cam.as_matrix(), T_expected.as_matrix(), atol=1e-9)
    assert np.allclose(frame.K, intr.K)
    assert np.allclose(w.scene.T_world_cam.as_matrix(), before.as_matrix())  # the scene camera is back
    assert w.scene.intrinsics != intr
    # the object's silhouette lies where its mesh projects (a known set of world points)
    obj = w.scene.objects[w.target_k]
    pts = (frame.T_world_cam.inverse() @ T_world_obj).transform_points(np.asarray(obj.mesh.vertices))
    uv = intr.project(pts)
    ys, xs = np.nonzero(frame.instance == w.target_k)
    assert len(xs) > 100
    assert abs(xs.min() - uv[:, 0].min()) < tol and abs(xs.max() - uv[:, 0].max()) < tol
    assert abs(ys.min() - uv[:, 1].min()) < tol and abs(ys.max() - uv[:, 1].max()) < tol
    # the D405's depth: the can's top at its distance along the optical axis
    z = frame.depth[frame.instance == w.target_k]
    assert pts[:, 2].min() - 0.005 < np.median(z) < pts[:, 2].max() + 0.005
    env.close()


def test_a_gripper_without_a_wrist_mount_answers_in_one_line(monkeypatch, standin_library, fast_world):
    from envs.robots import wrist_camera

    monkeypatch.setattr(wrist_camera, "WRIST_MOUNTS", {"franka_hand": wrist_camera.T_GRASP_WRIST_CAM})
    with pytest.raises(EnvConfigError, match="gripper '2f85' has no wrist camera mount"):
        _env(standin_library, fast_world, loop=LoopConfig("closed", "wrist"))


# -- the loop ------------------------------------------------------------------------------
def test_a_static_target_gives_the_open_loops_attempt_in_a_closed_loop(standin_library, fast_world):
    env = _env(standin_library, fast_world)
    open_info = _episode(env)
    env.close()
    for camera in ("scene", "wrist"):
        env = _env(standin_library, fast_world, loop=LoopConfig("closed", camera))
        info = _episode(env)
        env.close()
        assert info["outcome"] == open_info["outcome"] == "success"
        assert info["n_estimates"] > 20 and info["n_replans"] == 0  # the oracle's target did not move
        assert info["target_final_height"] == pytest.approx(open_info["target_final_height"], abs=1e-6)
        assert info["time_to_grasp"] == pytest.approx(open_info["time_to_grasp"])


def test_with_a_fixed_latency_the_applied_pose_of_a_sliding_target_lags_by_speed_times_latency(
        standin_library, fast_world):
    speed, latency = 0.04, 0.15
    env = _env(standin_library, fast_world, loop=LoopConfig("closed", "scene", latency=latency), motion=f"slide:{speed}")
    info = _episode(env, seed=1)  # the can stands: the belt carries it at its speed (on its side, seed 0, it rolls)
    env.close()
    applied = info["loop_applied"]
    assert all(b - a == pytest.approx(latency, abs=0.011) for a, b, _ in applied)  # applied on the next control step
    # frames are not taken faster than estimates return: 1 / 10 Hz < 150 ms
    gaps = np.diff([a for a, _, _ in applied])
    assert gaps.min() >= latency - 1e-6
    lags = [e for a, _, e in applied[1:] if e is not None and a < 2.0]  # before the fingers touch it
    assert len(lags) >= 5
    assert np.median(lags) == pytest.approx(speed * latency, abs=0.0015)
    assert info["n_replans"] >= 1


def test_an_out_of_view_target_keeps_the_last_estimate():
    T_obj = Pose(np.eye(3), [0.5, 0.0, 0.8])
    T_grasp = Pose(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 0.85])
    seen = [None, None, Pose(np.eye(3), [0.53, 0.0, 0.8])]
    plans = []

    def plan(T):
        plans.append(T)
        return 7, Pose(T_grasp.R, T.t + [0.0, 0.0, 0.05])

    loop = ClosedLoop(LoopConfig("closed", replan_hz=10.0), lambda: seen.pop(0), plan, lambda: T_obj, T_obj, T_grasp,
                      3, 0.0)
    for step in range(11):  # frames at 0.1 and 0.2 s see nothing
        loop.tick(step * 0.02)
        assert loop.goal_target(step * 0.02) is T_grasp
    assert plans == [] and loop.trace.n_estimates == 3  # the first image's and two frames
    for step in range(11, 16):  # the frame at 0.3 s sees the target 3 cm away
        loop.tick(step * 0.02)
    assert len(plans) == 1 and loop.trace.n_replans == 1 and loop.trace.grasp_switches == 1
    assert np.allclose(loop.goal_target(0.3).t, [0.53, 0.0, 0.85])
    # the commanded grasp moves there at no more than max_goal_speed
    g0 = loop.goal(0.32, 0.02)
    assert np.linalg.norm(g0.t - T_grasp.t) == pytest.approx(0.3 * 0.02)


def test_the_constant_velocity_filter_finds_the_speed_and_predicts_over_the_latency():
    cfg = LoopConfig("closed", filter="cv")
    v = np.array([0.05, -0.02, 0.0])
    speed_errors, predicted_errors = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        f = ConstantVelocityFilter(Pose(np.eye(3), [0.0, 0.0, 0.8]), 0.0, cfg)
        for k in range(1, 20):  # 10 Hz, 2 mm noise
            t = 0.1 * k
            f.update(Pose(np.eye(3), [0.0, 0.0, 0.8] + v * t + rng.normal(0, 0.002, 3)), t)
        speed_errors.append(np.linalg.norm(f.velocity - v))
        predicted_errors.append(np.linalg.norm(f.pose(1.9 + 0.3).t - ([0.0, 0.0, 0.8] + v * 2.2)))
    assert np.median(speed_errors) < 0.008  # [m/s]
    assert np.median(predicted_errors) < 0.004  # 0.3 s ahead; holding the last pose would be 16 mm off


def test_the_noisy_oracle_scales_with_depth_in_a_closed_loop_only():
    from sim.camera import ViewpointConfig
    from t6d.detection import Detection
    from t6d.estimators import NOISE_REFERENCE_DEPTH, FrameContext, NoisyOracleEstimator

    assert NOISE_REFERENCE_DEPTH == pytest.approx(np.mean(ViewpointConfig().distance))
    est = NoisyOracleEstimator(10.0, 0.0, seed=0)
    rgb, K = np.zeros((4, 4, 3), np.uint8), np.eye(3)

    def spread(z, closed):
        est.reset(1)
        est.set_frame_context(FrameContext(Pose(np.eye(3), np.zeros(3)), 0.0, "wrist", closed))
        t = []
        for _ in range(400):
            est.set_ground_truth([Detection(4, 1.0, Pose(np.eye(3), [0.0, 0.0, z]))])
            t.append(est.estimate(rgb, None, K)[0].t[0])
        return np.std(t)

    assert spread(0.3, False) == pytest.approx(0.010, rel=0.1)
    assert spread(0.3, True) == pytest.approx(0.010 * 0.3 / NOISE_REFERENCE_DEPTH, rel=0.1)
    assert spread(NOISE_REFERENCE_DEPTH, True) == pytest.approx(0.010, rel=0.1)


# -- a target that moves ---------------------------------------------------------------------
def test_a_belt_carries_the_target_at_its_speed_and_the_open_loop_misses_it(standin_library, fast_world):
    env = _env(standin_library, fast_world, motion="slide:0.05")
    env.reset(seed=1)
    w = env.unwrapped.world
    start = w.scene.T_world_obj(w.target_k).t
    info = env.step(0)[4]
    assert info["outcome"] != "success"  # the hand went where the can was
    assert w.scene.data.time > 2.0
    env.close()
    env = _env(standin_library, fast_world, motion="slide:0.05")
    env.reset(seed=1)
    w = env.unwrapped.world
    assert np.allclose(w.scene.T_world_obj(w.target_k).t, start)  # the same scene, seed for seed
    from envs.motion import MotionDriver

    driver = MotionDriver(w.scene.model, w.scene.data, w.config.motion, w.motion_plan, w.scene.body_ids[w.target_k])
    import mujoco

    driver.start()
    mujoco.mj_step(w.scene.model, w.scene.data, nstep=500)  # 1 s
    moved = w.scene.T_world_obj(w.target_k).t - start
    assert np.linalg.norm(moved[:2]) == pytest.approx(0.05, rel=0.03)
    assert np.allclose(moved[:2] / np.linalg.norm(moved[:2]), w.motion_plan.direction, atol=0.05)
    env.close()


def test_the_closed_loop_follows_a_sliding_target(standin_library, fast_world):
    env = _env(standin_library, fast_world, loop=LoopConfig("closed", "wrist", latency=0.05), motion="slide:0.03")
    info = _episode(env)
    env.close()
    assert info["outcome"] == "success", info["detail"]
    assert info["n_replans"] >= 2 and info["time_to_grasp"] > 2.5


@pytest.mark.parametrize("text, words", [
    ("slide:-0.1", "finite number >= 0"), ("walk:1", "none, slide:V or push:V"), ("slide:fast", "a number"),
    ("slide", "none, slide:V or push:V")])
def test_a_bad_motion_is_one_line(text, words):
    with pytest.raises(EnvConfigError, match=words):
        TargetMotion.parse(text)


# -- t6d bench --------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--loop", "closed", "--replan-hz", "0"], "expected a finite number > 0, found '0'"),
    (["--loop", "closed", "--replan-hz", "nan"], "expected a finite number > 0"),
    (["--motion", "slide:-0.02"], "the speed must be a finite number >= 0 m/s"),
    (["--latency-ms", "-1"], "expected a finite number >= 0, found '-1'"),
    (["--camera", "wrist", "--filter", "cv"], "--camera and --filter are for --loop closed"),
    (["--loop", "closed", "--wrist-image", "640x480"], "--wrist-image is for --camera wrist"),
    (["--loop", "closed", "--scene", "clutter"], "loop closed is for scene single"),
    (["--motion", "push:0.1", "--scene", "clutter"], "a moving target (motion) is for scene single"),
])
def test_bad_loop_options_answer_in_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    code, _, err = bench_main(tmp_path, capsys, "--estimator", "oracle", "--objects", str(SOUP), "--seeds", "1", *args)
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) <= 2 and not (tmp_path / "out" / "records.jsonl").exists()


def test_closed_loop_bench_records_are_identical_across_runs_and_report_the_loop(tmp_path):
    from benchmark.grid import TIMING_FIELDS

    args = ["--estimator", "oracle,noisy", "--noise", "10,10", "--objects", str(SOUP), "--seeds", "1", "--seed-offset", "1",
            "--loop", "closed", "--camera", "wrist", "--motion", "slide:0.03", "--latency-ms", "40", "--filter", "cv"]
    runs = []
    for out in ("a", "b"):
        result = run_bench(tmp_path, *args, out=out)
        assert result.returncode == 0, result.stderr
        assert "latency fixed (--latency-ms): oracle 40 ms" in result.stdout
        lines = (tmp_path / out / "records.jsonl").read_text().splitlines()
        runs.append(sorted(({k: v for k, v in json.loads(line).items() if k not in TIMING_FIELDS} for line in lines),
                           key=lambda r: r["key"]))
    assert runs[0] == runs[1]
    r = next(r for r in runs[0] if r["estimator"] == "oracle")
    assert r["key"] == "oracle|4|1|closed:wrist-320x240@10Hz|filter=cv|motion=slide:0.03|latency=40ms|depth=kinect|rgb=d435"
    assert (r["loop"], r["camera"], r["wrist_image"], r["filter"], r["motion"], r["motion_speed"], r["latency_ms"]) == \
        ("closed", "wrist", "320x240", "cv", "slide:0.03", 0.03, 40.0)
    assert r["n_estimates"] > 10 and r["time_to_grasp"] is not None
    report = (tmp_path / "a" / "report.md").read_text()
    assert "## Open and closed loop" in report and (tmp_path / "a" / "success_vs_speed.png").is_file()


def test_a_measured_latency_is_calibrated_once_and_reused_on_resume(tmp_path):
    args = ["--estimator", "noisy", "--noise", "5,5", "--objects", str(SOUP), "--seeds", "1", "--motion", "slide:0.02"]
    first = run_bench(tmp_path, *args)
    assert first.returncode == 0, first.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    lat = summary["latency"]["noise t5mm r5deg"]
    assert lat["calls"] == 5 and lat["ms"] >= 0
    assert set(summary["latency"]) == {"oracle", "noise t5mm r5deg"}
    second = run_bench(tmp_path, *args)
    assert second.returncode == 0, second.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["latency"] == summary["latency"]
    assert len((tmp_path / "out" / "records.jsonl").read_text().splitlines()) == 2  # resumed: nothing redone


def test_the_commanded_grasp_never_jumps_when_the_goal_does():
    """The closed loop's command (GraspExecutor._command_towards): a desired pose within the step's
    speed and turn rate is commanded as it is; one beyond (a goal flipped by 180 deg, moved 1 m) is
    approached at those bounds, never jumped to."""
    from scipy.spatial.transform import Rotation

    from envs.grasp_execution import GraspExecConfig, GraspExecutor

    class Handles:
        def __init__(self):
            self.sent = []

        def set_target(self, data, T):
            self.sent.append(T)

    cfg = GraspExecConfig()
    ex = object.__new__(GraspExecutor)  # only the command's state: no scene needed
    ex.cfg, ex.d, ex.h = cfg, None, Handles()
    start = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 1.2])
    ex._command = start
    near = Pose(start.R @ Rotation.from_euler("z", 5, degrees=True).as_matrix(), start.t + [0.01, 0.0, 0.0])
    ex._command_towards(near)
    assert ex.h.sent[-1] is near  # within bounds: exactly the desired pose
    far = Pose(near.R @ Rotation.from_euler("x", 180, degrees=True).as_matrix(), near.t + [1.0, 0.0, 0.0])
    for _ in range(100):
        ex._command_towards(far)
    sent = ex.h.sent[1:]
    prev = [near] + sent[:-1]
    steps = [np.linalg.norm(a.t - b.t) for a, b in zip(sent, prev)]
    turns = [np.linalg.norm(Rotation.from_matrix(b.R.T @ a.R).as_rotvec()) for a, b in zip(sent, prev)]
    assert max(steps) <= cfg.max_command_speed * cfg.control_dt + 1e-12
    assert max(turns) <= cfg.max_command_rate * cfg.control_dt + 1e-9
    assert np.allclose(sent[-1].as_matrix(), far.as_matrix())  # and it gets there (1 m at 2.5 m/s: 20 steps)
