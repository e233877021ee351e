"""Pick and place (``--task place``): the goal, the final errors, the outcome rule, the placement from
the robot's belief, the record, the report's paired interval and the command line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.outcome import AfterPlace, Outcome, place_verdict
from envs.place_goal import PlaceConfig, PlaceGoal, draw_place_goal, place_errors, yaw_modulo
from envs.placement import yaw
from sim.pose import Pose


def test_yaw_is_taken_modulo_the_symmetry():
    assert yaw_modulo(170.0, 2) == pytest.approx(10.0) and yaw_modulo(-170.0, 2) == pytest.approx(10.0)
    assert yaw_modulo(170.0, 1) == pytest.approx(170.0) and yaw_modulo(95.0, 4) == pytest.approx(5.0)
    assert yaw_modulo(123.0, 0) == 0.0


def test_the_final_errors_are_the_centre_on_the_table_the_yaw_and_the_tilt():
    centre = np.array([0.01, -0.02, 0.05])  # the model centre is not the frame origin
    T_goal = Pose(yaw(0.3), np.array([0.1, 0.2, 0.45]))
    goal = PlaceGoal(T_goal, 0.2, 17.0, centre, 1)
    # turned by 7 deg about the vertical through the model centre, moved 6 mm along x and 3 mm up
    Rz = yaw(np.deg2rad(7.0))
    c_world = T_goal.R @ centre + T_goal.t
    R = Rz @ T_goal.R
    T_final = Pose(R, c_world + np.array([0.006, 0.0, 0.003]) - R @ centre)
    e = place_errors(T_final, goal)
    assert e.position == pytest.approx(0.006, abs=1e-9) and e.height == pytest.approx(0.003, abs=1e-9)
    assert e.yaw_deg == pytest.approx(7.0, abs=1e-6) and e.tilt_deg == pytest.approx(0.0, abs=1e-6)
    assert e.within(10, 10) and not e.within(5, 5)
    # tipped 30 deg about a horizontal axis: the tilt, not the yaw
    from scipy.spatial.transform import Rotation

    tipped = Pose(Rotation.from_rotvec([np.deg2rad(30.0), 0, 0]).as_matrix() @ T_goal.R, T_goal.t)
    assert place_errors(tipped, goal).tilt_deg == pytest.approx(30.0, abs=1e-6)


def test_the_goal_keeps_the_stable_pose_is_seeded_and_respects_table_reach_and_distractors(standin_library):
    from envs.place_goal import place_rng

    obj = standin_library.by_id(3)  # the sugar box stand-in
    T_rest = Pose(np.eye(3), np.array([0.0, 0.0, 0.4 + 0.0875]))
    cfg = PlaceConfig()
    draw = lambda rng, d=(): draw_place_goal(rng, T_rest, obj, cfg, (0.45, 0.35), (-0.55, 0.0), list(d))  # noqa: E731
    a, b = draw(place_rng(np.random.default_rng(5))), draw(place_rng(np.random.default_rng(5)))
    assert np.array_equal(a.T_world_obj.as_matrix(), b.T_world_obj.as_matrix())
    assert 0.15 <= a.distance <= 0.25 and 15.0 <= abs(a.yaw_deg) <= 90.0
    up = np.array([0.0, 0.0, 1.0])
    assert np.allclose(a.T_world_obj.R.T @ up, T_rest.R.T @ up)  # the same stable pose, turned about the vertical
    assert a.T_world_obj.t[2] == pytest.approx(T_rest.t[2])
    assert a.symmetry_order == 2  # a box about its face's normal
    pts = obj.points @ a.T_world_obj.R.T + a.T_world_obj.t
    assert np.all(np.abs(pts[:, 0]) <= 0.45 - 0.04) and np.all(np.abs(pts[:, 1]) <= 0.35 - 0.04)
    assert 0.30 <= np.linalg.norm(a.T_world_obj.t[:2] - [-0.55, 0.0]) <= 0.75
    # a distractor where that goal was: the goal moves away from it
    blocked = draw(place_rng(np.random.default_rng(5)), [(a.T_world_obj.t[:2], 0.05)])
    assert np.linalg.norm(blocked.T_world_obj.t[:2] - a.T_world_obj.t[:2]) > 0.1
    assert draw_place_goal(place_rng(np.random.default_rng(5)), T_rest, standin_library.by_id(4), cfg, (0.45, 0.35),
                           (-0.55, 0.0), []).symmetry_order in (0, 2)  # the can stand-in: upright 0, on its side 2


def test_the_place_outcome_rule():
    ok = AfterPlace(False, False, "", 0.001, True, 2.0)
    assert place_verdict(ok, 0.01, 20.0) == (Outcome.PLACED, "")
    assert place_verdict(dataclasses.replace(ok, tilt_deg=45.0), 0.01, 20.0)[0] == Outcome.TOPPLED
    assert place_verdict(dataclasses.replace(ok, release_height=0.03), 0.01, 20.0)[0] == Outcome.DROPPED
    assert place_verdict(dataclasses.replace(ok, lost_before_contact=True), 0.01, 20.0)[0] == Outcome.DROPPED
    assert place_verdict(dataclasses.replace(ok, on_table=False), 0.01, 20.0)[0] == Outcome.DROPPED
    hit = dataclasses.replace(ok, gripper_collided=True, collided_with="the table", tilt_deg=45.0)
    assert place_verdict(hit, 0.01, 20.0) == (Outcome.COLLISION, "the gripper touched the table while placing")


@pytest.fixture(scope="module")
def place_world(standin_library, fast_grasp_set):
    from envs.world import GraspWorld
    from envs.world_config import TaskConfig, WorldConfig

    world = GraspWorld(standin_library, WorldConfig(grasp_set=fast_grasp_set, gripper="builtin",
                                                    task=TaskConfig(place=PlaceConfig())))
    yield world
    world.close()


@pytest.mark.parametrize("obj_id", [3, 9])
def test_an_error_the_fingers_cannot_recentre_carries_into_the_placement(place_world, obj_id):
    """An estimate 8 mm off along the grasp's y axis (along the pads' faces: closing does not move
    the object that way) lands 8 mm off the goal, within 2 mm / 2 deg; the exact estimate lands on
    it; the in-hand slip, measured apart, stays under 2 mm."""
    from t6d.detection import Detection

    w = place_world
    out = {}
    for delta in (0.0, 0.008):
        w.build(np.random.default_rng(1), obj_id)
        ref = w.reference_grasp()
        y = w.T_world_target_rest.R @ ref.T_obj_grasp.R[:, 1]
        T_est = Pose(w.T_world_target_rest.R, w.T_world_target_rest.t + delta * y)
        result = w.attempt([Detection(obj_id, 1.0, w.scene.T_world_cam.inverse() @ T_est)],
                           frame=w.render(images=False), truth_scene=True)
        assert result.outcome == Outcome.PLACED, result.detail
        out[delta] = result.place
    exact, off = out[0.0], out[0.008]
    assert exact.position < 0.002 and exact.yaw_error_deg < 2.0 and exact.tilt_deg < 2.0
    assert abs(off.position - 0.008) < 0.002 and off.yaw_error_deg < 2.0 and off.tilt_deg < 2.0
    assert off.slip < 0.002 and exact.slip < 0.002 and off.contact == "force"
    assert [ok for _, _, ok in off.within] == [False, True, True]  # 5 / 10 / 20 mm


def test_a_place_episode_is_recorded_with_its_errors_and_the_report_tells_estimators_apart(tmp_path):
    from bench_cli import run_bench

    from benchmark.runner import read_records

    done = run_bench(tmp_path, "--task", "place", "--objects", "3", "--seeds", "2", "--estimator", "oracle,noisy",
                     "--noise", "10,10", "--depth-noise", "off", "--rgb-noise", "off")
    assert done.returncode == 0, done.stderr
    records = read_records(tmp_path / "out")
    assert len(records) == 4 and all(r["task"] == "place" and "|task=place" in r["key"] for r in records)
    oracle = [r for r in records if r["estimator"] == "oracle"]
    assert all(r["outcome"] == "placed" and r["success"] and r["place_pos_err_mm"] < 5 for r in oracle)
    assert all(r["place_within_10mm_10deg"] == r["success"] for r in records if r["outcome"] == "placed")
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Pick and place" in report and "Discrimination" in report
    assert (tmp_path / "out" / "place_tolerance.png").is_file()


def test_the_fixed_policy_executes_the_true_poses_grasp_at_every_estimate_or_records_why_not(standin_library,
                                                                                           fast_grasp_set):
    from envs.world import GraspWorld
    from envs.world_config import TaskConfig, WorldConfig
    from t6d.detection import Detection

    world = GraspWorld(standin_library, WorldConfig(grasp_set=fast_grasp_set, gripper="builtin",
                                                    task=TaskConfig(grasp_policy="fixed")))
    try:
        world.build(np.random.default_rng(2), 3)
        ref = world.reference_grasp()
        T_rest, T_cam = world.T_world_target_rest, world.scene.T_world_cam
        executed = []
        for shift in ([0.0, 0.0, 0.0], [0.006, -0.004, 0.0]):
            T_est = Pose(yaw(np.deg2rad(4.0 * len(executed))) @ T_rest.R, T_rest.t + shift)
            result = world.attempt([Detection(3, 1.0, T_cam.inverse() @ T_est)], truth_scene=True)
            assert result.plan.n_feasible_grasps == 1  # the one grasp, never another
            T_grasp = Pose.from_matrix(result.plan.T_world_grasp)
            assert np.allclose((T_est.inverse() @ T_grasp).as_matrix(), ref.T_obj_grasp.as_matrix(), atol=1e-9)
            executed.append(result.outcome)
        assert executed[0] == Outcome.SUCCESS
        # an estimate upside down: the same grasp would come from below -- refused, not replaced
        flipped = Pose(T_rest.R @ np.diag([1.0, -1.0, -1.0]), T_rest.t)
        result = world.attempt([Detection(3, 1.0, T_cam.inverse() @ flipped)], truth_scene=True)
        assert result.outcome == Outcome.GRASP_INFEASIBLE and "from below" in result.detail
    finally:
        world.close()


@pytest.mark.parametrize("obj_id", [3, 9])
def test_the_tray_takes_an_object_within_its_clearance_and_refuses_one_a_clearance_off(standin_library,
                                                                                      fast_grasp_set, obj_id):
    """An estimate off along the grasp's y axis (which closing does not take out) by half the
    clearance: inserted; by the clearance and 4 mm more: the object lands on a wall, not inside."""
    from envs.tray import TrayConfig
    from envs.world import GraspWorld
    from envs.world_config import TaskConfig, WorldConfig
    from t6d.detection import Detection

    world = GraspWorld(standin_library, WorldConfig(grasp_set=fast_grasp_set, gripper="builtin", task=TaskConfig(
        place=PlaceConfig(), tray=TrayConfig(clearance=0.01))))
    try:
        inserted = {}
        for delta in (0.005, 0.014):
            world.build(np.random.default_rng(3), obj_id)
            ref = world.reference_grasp()
            T_rest = world.T_world_target_rest
            T_est = Pose(T_rest.R, T_rest.t + delta * (T_rest.R @ ref.T_obj_grasp.R[:, 1]))
            result = world.attempt([Detection(obj_id, 1.0, world.scene.T_world_cam.inverse() @ T_est)],
                                   truth_scene=True)
            assert result.place is not None, result.detail
            assert 0.005 <= result.place.insert.height <= 0.03
            inserted[delta] = (result.success, result.place.insert.inside)
        assert inserted[0.005] == (True, True) and inserted[0.014] == (False, False)
    finally:
        world.close()


def test_the_clearance_sweep_is_one_episode_per_clearance_each_in_the_key(tmp_path, capsys):
    from benchmark.grid import EstimatorSpec, build_grid
    from benchmark.scenarios.base import Scenario
    from benchmark.scenarios.insert import Insert
    from benchmark.scenarios.loops import OpenLoop
    from benchmark.scenarios.motion import Motion
    from benchmark.scenarios.single import SingleObject

    scenario = Scenario(SingleObject(), Insert(clearances=(5.0, 10.0, 20.0)), OpenLoop(), Motion())
    specs = build_grid([EstimatorSpec("oracle")], [3], [0, 1], scenario=scenario)
    assert [s.task.clearance_mm for s in specs] == [5.0, 10.0, 20.0] * 2
    assert len({s.key for s in specs}) == 6 and all(f"|clearance={s.task.clearance_mm:g}mm" in s.key for s in specs)


def test_newcombes_paired_interval():
    from benchmark.place_report import paired_difference

    same = paired_difference(np.array([True, False] * 10), np.array([True, False] * 10))
    assert same["difference"] == 0.0 and same["ci95"][0] <= 0 <= same["ci95"][1]
    apart = paired_difference(np.ones(30, bool), np.zeros(30, bool))
    assert apart["difference"] == 1.0 and apart["ci95"][1] == 1.0 and apart["ci95"][0] > 0.8
    # pairs 36 both / 12 first only / 2 second only / 0 neither: phi = -24 / sqrt(48 2 38 12) (negative,
    # uncorrected), the Wilson limits of 48/50 and 38/50 -> 0.2 in (0.0569, 0.3404)
    a = np.array([True] * 48 + [False] * 2)
    b = np.array([True] * 36 + [False] * 12 + [True] * 2)
    got = paired_difference(a, b)
    assert got["difference"] == pytest.approx(0.2) and got["ci95"] == pytest.approx([0.0569, 0.3404], abs=5e-5)
    assert (got["only_first"], got["only_second"]) == (12, 2)
    # concordant pairs (phi > 0, corrected by n / 2) narrow the interval against independent samples' width
    c = np.array([True] * 30 + [False] * 20)
    d = np.array([True] * 25 + [False] * 25)
    tight = paired_difference(c, d)["ci95"]
    assert tight[1] - tight[0] < 0.25 and tight[0] > 0


@pytest.mark.parametrize("args, message", [
    (("--task", "place", "--scene", "clutter"), "task place is for scene single"),
    (("--task", "place", "--motion", "slide:0.05"), "task place puts down a still target"),
    (("--task", "lift"), "invalid choice: 'lift'"),
    (("--grasp-policy", "random"), "invalid choice: 'random'"),
    (("--gripper", "franka-hand"), "argument --gripper: expected one of 2f85"),
    (("--task", "insert", "--clearance", "5,-2"), "expected numbers > 0 separated by commas"),
    (("--clearance", "5"), "--clearance is for --task insert"),
    (("--task", "insert", "--scene", "clutter"), "task insert is for scene single"),
    (("--task", "insert", "--motion", "push:0.1"), "task insert puts down a still target"),
    (("--task", "clear", "--scene", "clutter", "--grasp-policy", "fixed"), "--grasp-policy is for --task pick"),
])
def test_bad_place_arguments_answer_in_one_line(tmp_path, capsys, args, message):
    from bench_cli import bench_main

    code, out, err = bench_main(tmp_path, capsys, "--objects", "3", *args)
    assert code != 0 and message in err and "Traceback" not in err
