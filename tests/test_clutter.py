"""Clutter (issue #19): piles, the target rule, planning among neighbours, outcomes among them,
clearing a table, and the command line's answers to bad scene options. Stand-in objects and the
built-in gripper: fast and the same on every machine."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from envs.obstacles import gripper_collides, observed_obstacles
from envs.robots.geometry import ROBOTIQ_2F85
from envs.pile import ClutterConfig, PileState
from envs.world import GraspWorld
from sim.pose import Pose
from sim.scene import SceneConfig

from benchmark.scenarios.base import Scenario
from benchmark.scenarios.clear import Clear
from benchmark.scenarios.loops import OpenLoop
from benchmark.scenarios.motion import Motion
from benchmark.scenarios.pick import Pick
from benchmark.scenarios.pile import Pile
from benchmark.scenarios.single import SingleObject
from bench_cli import bench_main, run_bench

GRIPPER_BACK_Z = ROBOTIQ_2F85.back_z
PILE = Scenario(Pile(), Pick(), OpenLoop(), Motion())  # the pile a clutter grid makes by default

SUGAR, SOUP, GELATIN, WOOD, PUDDING, CRACKER = 3, 4, 8, 16, 7, 2
DOWN = np.diag([1.0, -1.0, -1.0])  # a grasp frame approaching straight down, closing along world x


@pytest.fixture
def world(standin_library, fast_world):
    w = GraspWorld(standin_library, dataclasses.replace(fast_world, scene_kind="clutter", gripper="builtin"))
    yield w
    w.close()


def _pile(world, obj_ids, poses, camera=None):
    """A crafted pile: ``obj_ids`` at ``poses``, settled, the camera looking down on it."""
    from sim.camera import look_at

    world.close_scene()
    world._fell_off = 0
    world._look_seed = 0
    world._settle_pile(0, list(obj_ids), list(poses))
    top = world.config.scene.table_top_z
    world.scene.set_camera(camera or look_at(np.array([0.0, -0.5, top + 0.8]), np.array([0.0, 0.0, top])))
    world._make_renderer()
    return world._visibility()


def _ready_to_attempt(world, n_touching: int, source: str = "poses") -> None:
    """A crafted pile made ready for ``world.attempt``: instance 0 the target, its facts settled, the
    estimated episodes planning among ``source``."""
    from envs.attempt_result import PileFacts, SceneFacts

    world.target_k = 0
    world._finish_build(np.random.default_rng(0))
    world.placement = SceneFacts(-1, True, True, None, PileFacts(2, 1.0, n_touching, 0, 0))
    world.config = dataclasses.replace(world.config, clutter=dataclasses.replace(
        world.config.clutter, obstacles=dataclasses.replace(world.config.clutter.obstacles, source=source)))


def _upright(obj, x, y, top=0.4):
    """An upright stand-in (its primitive's z axis up) standing on the table at (x, y)."""
    half_height = obj.primitive[-1] / 2
    return Pose(np.eye(3), [x, y, top + half_height + 0.001])


# -- the gripper's swept volume -------------------------------------------------------------
def _naive_collides(points, R, t, width, approach_start, margin):
    """The same test, one grasp and one point at a time (the reference)."""
    from envs.robots.geometry import ROBOTIQ_2F85 as _H
    GRIPPER_BOXES, tip_z = _H.boxes, _H.tip_z
    FINGER_HALF_Y, FINGER_OUTER_X = _H.finger_half_y, _H.finger_outer_x

    out = []
    for Ri, ti, wi in zip(R, t, width):
        hit = False
        for p in points:
            x, y, z = Ri.T @ (p - ti)
            for (x0, x1), yy, (_, z1) in GRIPPER_BOXES:
                lo = x0 - margin if x0 > 0 else -1.0
                if lo <= abs(x) <= x1 + margin and abs(y) <= yy + margin and \
                        GRIPPER_BACK_Z - approach_start - margin <= z <= z1 + margin:
                    hit = True
            if abs(x) <= FINGER_OUTER_X + margin and abs(y) <= FINGER_HALF_Y + margin and \
                    GRIPPER_BACK_Z <= z <= tip_z(wi) + margin:
                hit = True
        out.append(hit)
    return np.array(out)


def test_swept_gripper_test_matches_the_reference_on_random_grasps():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    R = Rotation.random(40, random_state=1).as_matrix()
    t = rng.uniform(-0.1, 0.1, (40, 3))
    width = rng.uniform(0.01, 0.07, 40)
    points = rng.uniform(-0.4, 0.4, (40, 3))
    fast = gripper_collides(points, R, t, width, 0.2, 0.004, chunk=7)
    assert fast.any() and not fast.all()
    assert np.array_equal(fast, _naive_collides(points, R, t, width, 0.2, 0.004))


def test_a_neighbour_beside_a_finger_or_on_the_approach_blocks_the_grasp():
    R, t, w = DOWN[None], np.array([[0.0, 0.0, 0.45]]), np.array([0.03])
    finger = np.array([[0.055, 0.0, 0.45]])  # where the open finger comes down (x 43-75 mm)
    above = np.array([[0.0, 0.0, 0.70]])  # on the approach, 25 cm above the grasp
    aside = np.array([[0.0, 0.10, 0.45]])  # 10 cm off across the closing axis
    assert gripper_collides(finger, R, t, w, 0.2)[0]
    assert gripper_collides(above, R, t, w, 0.2)[0]
    assert not gripper_collides(aside, R, t, w, 0.2)[0]
    assert not gripper_collides(above, R, t, w, 0.0)[0]  # no approach to sweep: only at the grasp


def test_the_planner_refuses_a_grasp_through_a_neighbour_and_takes_it_when_the_neighbour_moves(world):
    lib = world.library
    soup, wood = lib.by_id(SOUP), lib.by_id(WOOD)
    # the wood block (20 cm tall) right beside the soup can: the grasps whose fingers pass it are refused
    _pile(world, [SOUP, WOOD], [_upright(soup, 0.0, 0.0), _upright(wood, 0.085, 0.0)])
    T = world.scene.T_world_obj(0)
    free_all, _, _, _ = world.planner.plan(T, 0)
    near, R, t, _ = world.planner.plan(T, 0, obstacles=world.true_obstacles(0))
    assert 0 < len(near) < len(free_all)
    # each kept grasp really clears the block; a refused one does not
    refused = np.setdiff1d(free_all, near)
    Rr, tr = world.prep(SOUP).grasps.transformed(T)
    pts = world.true_obstacles(0)
    assert not gripper_collides(pts, R, t, world.prep(SOUP).grasps.width[near], 0.2).any()
    assert gripper_collides(pts, Rr[refused], tr[refused], world.prep(SOUP).grasps.width[refused], 0.2).all()
    # the same grasps are taken once the block stands 30 cm away
    _pile(world, [SOUP, WOOD], [_upright(soup, 0.0, 0.0), _upright(wood, 0.4, 0.3)])
    far, _, _, _ = world.planner.plan(world.scene.T_world_obj(0), 0, obstacles=world.true_obstacles(0))
    assert len(far) == len(free_all)


def test_the_target_rule_wants_visibility_and_a_collision_free_grasp(world):
    from sim.camera import look_at

    lib = world.library
    soup, sugar, gelatin = lib.by_id(SOUP), lib.by_id(SUGAR), lib.by_id(GELATIN)
    top = world.config.scene.table_top_z
    # the can hidden from a low camera behind the sugar box; the gelatin box in the open
    camera = look_at(np.array([0.0, -0.6, top + 0.09]), np.array([0.0, 0.0, top + 0.05]))
    from envs.placement import yaw

    sugar_across = _upright(sugar, 0.0, -0.05)
    sugar_across = Pose(yaw(np.pi / 2), sugar_across.t)  # its 89 mm side faces the camera
    poses = [_upright(soup, 0.0, 0.05), sugar_across, _upright(gelatin, 0.08, -0.2)]
    visib = _pile(world, [SOUP, SUGAR, GELATIN], poses, camera)
    k_soup = [o.obj_id for o in world.scene.objects].index(SOUP)
    assert visib[k_soup] < world.config.clutter.min_visib_fract
    eligible = [world.scene.objects[k].obj_id for k in world.eligible_targets(visib)]
    assert SOUP not in eligible and GELATIN in eligible
    # seen from above, the can is visible and admits a grasp: it qualifies
    visib = _pile(world, [SOUP, SUGAR, GELATIN], poses,
                  look_at(np.array([0.0, -0.05, top + 0.9]), np.array([0.0, 0.0, top])))
    assert SOUP in [world.scene.objects[k].obj_id for k in world.eligible_targets(visib)]
    # a pool with no graspable object (the master chef can is wider than the stroke): a clear error
    from envs.errors import EnvConfigError

    with pytest.raises(EnvConfigError, match="qualified as a target"):
        GraspWorld(world.library, dataclasses.replace(world.config, clutter=ClutterConfig(n_objects=(1, 1),
                                                                                         max_redraws=1))).build_pile(
            np.random.default_rng(0), [1])


def test_piles_are_seeded_and_report_their_target(world):
    a = world.build_pile(np.random.default_rng(3), world.library.obj_ids)
    ids, info = [o.obj_id for o in a.objects], dict(world.placement_info)
    assert 4 <= info["n_objects"] == len(ids) <= 8 and len(set(ids)) == len(ids)
    assert info["target_visib_fract"] >= 0.3 and info["scene"] == "clutter"
    assert world.target_k in world.eligible_targets(world._visibility())
    poses = [world.scene.T_world_obj(k).t for k in range(len(ids))]
    b = world.build_pile(np.random.default_rng(3), world.library.obj_ids)
    assert [o.obj_id for o in b.objects] == ids and world.placement_info == info
    assert all(np.array_equal(world.scene.T_world_obj(k).t, p) for k, p in enumerate(poses))


def test_the_collision_scene_of_an_estimated_episode_reads_no_ground_truth(world):
    """The obstacles come from the image and the detections: moving a neighbour in the simulation
    after the image was taken changes nothing, and the world plans in exactly those points."""
    import mujoco

    from t6d.detection import target_estimate

    world.config = dataclasses.replace(world.config, clutter=dataclasses.replace(
        world.config.clutter, obstacles=dataclasses.replace(world.config.clutter.obstacles, source="depth+poses")))
    world.build_pile(np.random.default_rng(5), world.library.obj_ids)
    frame = world.render()
    dets = world.ground_truth(frame)
    target = target_estimate(dets, world.scene.objects[world.target_k].obj_id).detection
    args = (frame.depth, frame.K, frame.T_world_cam, dets, target, world.library, world.config.scene.table_top_z,
            world.config.clutter.obstacles)
    before = observed_obstacles(*args)
    seen = {}
    plan = world.planner.plan

    def spy(T, k, obstacles=None, only=None):
        seen["obstacles"] = obstacles
        return plan(T, k, obstacles=obstacles, only=only)

    world.planner.plan = spy
    world.true_obstacles = lambda k: pytest.fail("an estimated episode read the true collision scene")
    other = next(k for k in range(len(world.scene.objects)) if k != world.target_k)
    adr = world.scene.model.jnt_qposadr[world.scene.model.body_jntadr[world.scene.body_ids[other]]]
    world.scene.data.qpos[adr:adr + 3] = [2.0, 2.0, 0.1]  # the neighbour is gone from the table
    mujoco.mj_forward(world.scene.model, world.scene.data)
    world.planner._reference[world.target_k] = None  # scoring's reference grasp (ground truth by design) is not the question here
    world.attempt(dets, frame=frame, truth_scene=False)
    assert np.array_equal(seen["obstacles"], before) and len(before) > 100
    assert np.array_equal(observed_obstacles(*args), before)


def test_wrong_object_when_the_gripper_lifts_a_neighbour(world):
    """An estimate of the target placed on a neighbour (planned without obstacles): the gripper
    lifts the neighbour, and the outcome says so."""
    from t6d.detection import Detection

    lib = world.library
    sugar = lib.by_id(SUGAR)
    top = world.config.scene.table_top_z
    _pile(world, [PUDDING, SUGAR], [Pose(np.eye(3), [0.0, 0.15, top + 0.045]), _upright(sugar, 0.0, -0.1)])
    _ready_to_attempt(world, n_touching=1)
    # the pudding box's "estimate": the sugar box's true pose with the pudding's label
    T_cam_sugar = world.scene.T_world_cam.inverse() @ world.scene.T_world_obj(1)
    result = world.attempt([Detection(PUDDING, 1.0, T_cam_sugar)], truth_scene=False)
    assert result.outcome == "wrong_object", result.detail
    assert sugar.name in result.detail and result.neighbours.neighbour_max_push > 0.1
    info = result.as_info()
    assert info["outcome"] == "wrong_object" and info["detail"] == result.detail and info["touched_neighbour"] is not None


def test_a_pile_that_never_settles_is_unstable_and_the_episode_ends(standin_library, fast_world):
    import gymnasium as gym

    import envs  # noqa: F401

    cfg = dataclasses.replace(fast_world, scene_kind="clutter", gripper="builtin", scene=SceneConfig(max_settle_time=0.01))
    env = gym.make("t6d/YCBGraspTask-v2", library=standin_library, estimator="oracle", config=cfg, observe_images=False)
    _, info = env.reset(seed=0)
    assert info["settled"] is False
    _, reward, terminated, _, info = env.step(0)
    assert terminated and reward == 0 and info["outcome"] == "unstable" and "did not settle" in info["detail"]
    env.close()


# -- the command line -----------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--scene", "pile"], "invalid choice: 'pile'"),
    (["--task", "sweep", "--scene", "clutter"], "invalid choice: 'sweep'"),
    (["--scene", "clutter", "--clutter-objects", "0,3"], "1 <= MIN <= MAX <= 10"),
    (["--scene", "clutter", "--clutter-objects", "6,4"], "1 <= MIN <= MAX <= 10"),
    (["--scene", "clutter", "--clutter-objects", "4,11"], "1 <= MIN <= MAX <= 10"),
    (["--scene", "clutter", "--clutter-objects", "four"], "MIN,MAX"),
    (["--task", "clear"], "task clear clears a pile: it needs scene clutter"),
    (["--scene", "clutter", "--max-attempts", "3"], "--max-attempts is for --task clear"),
])
def test_bad_scene_options_answer_in_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    code, _, err = bench_main(tmp_path, capsys, *args)
    assert code == 2 and message in err
    assert len(err.strip().splitlines()) <= 3 and "Traceback" not in err
    assert not (tmp_path / "out" / "records.jsonl").exists()


def test_a_pool_without_a_graspable_object_answers_in_one_line(tmp_path):
    res = run_bench(tmp_path, "--scene", "clutter", "--objects", "1", "--estimator", "oracle", "--seeds", "1",
                 "--clutter-objects", "1,1")
    assert res.returncode == 2 and "qualified as a target" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_clearing_runs_per_attempt_resumes_and_stops_after_two_failures(tmp_path):
    """Oracle: attempts until the sequence ends, one record each, the pile shrinking; a resumed
    run (its last records lost) gives the same records. A hopeless estimator (poses 40 cm off):
    the sequence ends after two failures."""
    from benchmark.grid import TIMING_FIELDS

    args = ["--scene", "clutter", "--task", "clear", "--seeds", "1", "--clutter-objects", "4,4", "--objects",
            "3,4,7,8,9,21", "--max-attempts", "2"]
    res = run_bench(tmp_path, *args, "--estimator", "oracle")
    assert res.returncode == 0, res.stderr
    path = tmp_path / "out" / "records.jsonl"
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["attempt"] for r in records] == list(range(len(records))) and 1 <= len(records) <= 2
    assert records[-1]["sequence_end"] and all(r["sequence_end"] is None for r in records[:-1])
    assert [r["objects_left"] for r in records] == sorted((r["objects_left"] for r in records), reverse=True)
    for r in records[:-1]:
        assert PileState.from_json(r["pile_state"]).target >= 0
    if len(records) > 1:  # resume after losing the last attempt's record: the same record again
        path.write_text("".join(json.dumps(r) + "\n" for r in records[:-1]))
        res = run_bench(tmp_path, *args, "--estimator", "oracle")
        again = [json.loads(line) for line in path.read_text().splitlines()]
        strip = lambda r: {k: v for k, v in r.items() if k not in TIMING_FIELDS}  # noqa: E731
        assert strip(again[-1]) == strip(records[-1])
    res = run_bench(tmp_path, *args, "--estimator", "noisy", "--noise", "400,0", out="hopeless")
    assert res.returncode == 0, res.stderr
    hopeless = [json.loads(line) for line in (tmp_path / "hopeless" / "records.jsonl").read_text().splitlines()]
    hopeless = sorted((r for r in hopeless if r["kind"] == "noisy"), key=lambda r: r["attempt"])  # the oracle runs beside
    assert [r["success"] for r in hopeless] == [False, False] and hopeless[-1]["sequence_end"] == "two_failures"


def test_single_scene_records_are_unchanged(monkeypatch):
    """A few single-object records pinned before clutter existed (outcome and pose errors)."""
    from benchmark.grid import EpisodeSpec, EstimatorSpec
    from benchmark.worker import init_worker, run_episode

    monkeypatch.delenv("T6D_MODELS_DIR", raising=False)
    init_worker(None, "cpu", 1, "2f85", "builtin")
    pinned = [
        (EpisodeSpec(EstimatorSpec("oracle"), SingleObject(6), 0, depth_noise="kinect", rgb_noise="d435"), "success", 1.7349865187167666e-17, 2270),
        (EpisodeSpec(EstimatorSpec("noisy", 10.0, 10.0), SingleObject(2), 1, depth_noise="kinect", rgb_noise="d435"), "slipped", 0.023273817462289504, 604),
        (EpisodeSpec(EstimatorSpec("noisy", family="ray", level=20.0), SingleObject(3), 2, depth_noise="kinect", rgb_noise="d435"), "success",
         0.01999999999999999, 1194),
    ]
    for spec, outcome, add, n_feasible in pinned:
        r = run_episode(spec)
        assert (r["outcome"], r["scene"]) == (outcome, "single"), spec.key
        # The grasp set comes from ray casts on sampled surface points (envs.grasp_sets): another
        # trimesh / embreex release moves a few borderline grasps (2274 instead of 2270 on a fresh
        # machine on 2026-12-17, with 6fdcf76's own code too), so the count is pinned to 0.5 %.
        assert r["n_feasible_grasps"] == pytest.approx(n_feasible, rel=0.005), spec.key
        assert r["add"] == pytest.approx(add, rel=1e-9, abs=1e-15), spec.key


# -- grid, records, report (pure) -----------------------------------------------------------
def test_clutter_keys_name_the_pool_and_single_keys_stay_as_they_were():
    from benchmark.grid import EpisodeSpec, EstimatorSpec, build_grid

    oracle = EstimatorSpec("oracle")
    assert EpisodeSpec(oracle, SingleObject(5), 3, depth_noise="kinect", rgb_noise="d435").key == "oracle|5|3|depth=kinect|rgb=d435"
    grid = build_grid([oracle, EstimatorSpec("noisy", 10.0, 10.0)], list(range(1, 22)), [0, 1], "kinect", "d435",
                      scenario=PILE)
    assert [s.key for s in grid[:2]] == ["oracle|clutter4-8:1-21|0|obstacles=carved|depth=kinect|rgb=d435",
                                         "noise t10mm r10deg|clutter4-8:1-21|0|obstacles=carved|depth=kinect|rgb=d435"]
    clear = build_grid([oracle], [4, 5, 10, 14, 21], [7], scenario=Scenario(Pile(n_objects=(6, 6)), Clear(), OpenLoop(), Motion()))[0]
    nxt = dataclasses.replace(clear, task=Clear(attempt=2, pile_state="{}"), scene=dataclasses.replace(clear.scene, obstacles="depth"))
    assert nxt.key == "oracle|clear6-6:4,5,10,14,21|7|attempt=2|obstacles=depth" and nxt.sequence_key == \
        "oracle|clear6-6:4,5,10,14,21|7|attempt=0|obstacles=depth"
    assert EpisodeSpec.from_dict(json.loads(json.dumps(nxt.to_dict()))) == nxt
    with pytest.raises(ValueError, match="task clear clears a pile: it needs scene clutter"):
        build_grid([oracle], [4], [0], scenario=Scenario(SingleObject(), Clear(), OpenLoop(), Motion()))


def _record(label, scene, seed, success, **kw):
    r = dict(key=f"{label}|{scene}|{seed}|{kw.get('attempt')}", estimator=label, kind="oracle" if label == "oracle"
             else "noisy", obj_id=4, object="005_tomato_soup_can", seed=seed, symmetric=False, add=0.001, adds=0.001,
             add_s=0.001, rot_err_deg=0.0, trans_err_mm=1.0, outcome="success" if success else "missed",
             success=success, wall_time=1.0, scene="single" if scene == "single" else "clutter",
             task="clear" if scene == "clear" else "pick")
    if scene != "single":
        r.update(n_objects=6, target_visib_fract=0.95 if success else 0.4, n_touching=1, neighbour_max_push_mm=3.0,
                 neighbours_off_table=1 if success else 0, redraws=0, collision_with=None, plan_time=0.1)
    r.update(kw)
    return r


def test_the_report_puts_single_and_clutter_side_by_side_and_sums_up_clearing(tmp_path):
    from benchmark.report import write_report
    from benchmark.scenes_report import clearing_summary

    records = [_record("oracle", "single", s, True) for s in range(4)]
    records += [_record("oracle", "clutter", s, s < 3) for s in range(4)]
    # two clearing runs of piles of 6: one picks 3 then fails twice, the other clears 2 and ends out of targets
    run0 = [(True, 5, None), (True, 4, None), (True, 3, None), (False, 3, None), (False, 3, "two_failures")]
    run1 = [(True, 5, None), (True, 4, "no_target")]
    for seed, run in ((0, run0), (1, run1)):
        records += [_record("oracle", "clear", seed, ok, attempt=i, objects_left=left, sequence_end=end)
                    for i, (ok, left, end) in enumerate(run)]
    summary = write_report(records, tmp_path)
    assert {"oracle", "oracle [clutter]", "oracle [clear]"} <= set(summary)
    text = (tmp_path / "report.md").read_text()
    assert "## Single and clutter side by side" in text and "| oracle | 100.0 (4) | 75.0 (4) | -25.0 | 100.0 (4) | -25.0 |" in text
    assert "## Clearing the table" in text and (tmp_path / "visibility.png").is_file()
    scenes = json.loads((tmp_path / "summary.json").read_text())["scenes"]
    assert scenes["kinds"] == ["single", "clutter", "clear"]
    assert scenes["neighbours"]["oracle [clutter]"]["successes_with_neighbour_off_table"] == 3
    clear = clearing_summary([{**r, "estimator": "oracle"} for r in records if r["task"] == "clear"])["oracle"]
    assert clear["piles"] == 2 and clear["percent_cleared"] == pytest.approx(100 * (3 / 6 + 2 / 6) / 2)
    assert clear["success_per_attempt"][3]["success_rate"] == 0.0 and clear["ends"] == {"two_failures": 1,
                                                                                       "no_target": 1}


def test_the_tolerance_study_runs_on_piles_in_two_rounds():
    from benchmark.tolerance_study import STUDY_FAMILIES, clutter_round_specs, family_levels

    first = clutter_round_specs([], [4, 5, 10], [0, 1, 2], 0, depth_noise="kinect", rgb_noise="d435", scenario=PILE)
    assert [(s.estimator.kind, s.seed, s.scene) for s in first] == [("oracle", i, Pile((4, 5, 10))) for i in range(3)]
    done = [{"kind": "oracle", "success": s != 1, "seed": s} for s in range(3)]
    second = clutter_round_specs(done, [4, 5, 10], [0, 1, 2], 1, scenario=PILE)
    assert sorted({s.seed for s in second}) == [0, 2]
    assert len(second) == 2 * sum(len(family_levels(f)) for f in STUDY_FAMILIES)


def test_clearing_ends_on_a_pile_left_with_nothing_graspable(world):
    """After a pick, a pile holding only the master chef can (wider than the stroke) has no target:
    the sequence ends there (``no_target``), with the can counted as left."""

    chef = world.library.by_id(1)
    _pile(world, [1], [_upright(chef, 0.0, 0.0)])
    world.target_k = 0
    world._finish_build(np.random.default_rng(0))
    end = Clear().sequence_fields({"success": True, "outcome": "success", "n_objects": 2}, 0, world)
    assert end["sequence_end"] == "no_target" and end["objects_left"] == 1 and end["pile_state"] is None
    assert end["failures"] == 0 and end["max_attempts"] == 4


def test_a_refusal_caused_by_a_neighbours_bad_pose_is_attributed_to_the_scene_model(world):
    """Issue 52's failure attribution: the target's estimate exact, a neighbour's estimate put onto the
    target (planning among the estimated poses): every grasp is refused; the same estimate planned among
    the true neighbours lifts, so the failure is the scene model's -- and the counterfactual leaves the
    simulation as the attempt left it."""
    from t6d.detection import Detection

    lib = world.library
    soup, wood = lib.by_id(SOUP), lib.by_id(WOOD)
    _pile(world, [SOUP, WOOD], [_upright(soup, 0.0, 0.0), _upright(wood, 0.4, 0.3)])
    _ready_to_attempt(world, n_touching=0)
    T_cam_soup = world.scene.T_world_cam.inverse() @ world.scene.T_world_obj(0)
    before = world._state()
    result = world.attempt([Detection(SOUP, 1.0, T_cam_soup), Detection(WOOD, 0.9, T_cam_soup)], truth_scene=False)
    assert result.outcome == "missed" and "among the neighbours" in result.detail
    assert result.scene_model_failure is True and result.as_info()["scene_model_failure"] is True
    np.testing.assert_array_equal(world._state(), before)  # the counterfactual grasp was undone
    honest = world.attempt([Detection(SOUP, 1.0, T_cam_soup)], truth_scene=True)  # the oracle: nothing asked
    assert honest.outcome == "success" and honest.scene_model_failure is None


def _carving_case(world, wood_y, shift):
    """Soup (the target, estimated exactly) and the wood block standing ``wood_y`` behind it, seen by a
    camera low in front; the block's estimate moved ``shift`` [m] towards the camera along its ray."""
    from sim.camera import look_at
    from t6d.detection import Detection

    lib = world.library
    soup, wood = lib.by_id(SOUP), lib.by_id(WOOD)
    top = world.config.scene.table_top_z
    cam = look_at(np.array([0.0, -0.9, top + 0.35]), np.array([0.0, 0.0, top + 0.05]))
    _pile(world, [SOUP, WOOD], [_upright(soup, 0.0, 0.0), _upright(wood, 0.0, wood_y)], camera=cam)
    world.target_k = 0
    frame = world.render(full_masks=False, images=True)
    T_cam_world = world.scene.T_world_cam.inverse()
    T_soup, T_wood = T_cam_world @ world.scene.T_world_obj(0), T_cam_world @ world.scene.T_world_obj(1)
    moved = Pose(T_wood.R, T_wood.t - shift * T_wood.t / np.linalg.norm(T_wood.t))
    duplicate = Pose(T_soup.R, T_soup.t + np.array([0.01, 0.0, 0.0]))  # a second query answering for the target
    return frame, [Detection(SOUP, 1.0, T_soup), Detection(WOOD, 0.9, moved), Detection(SOUP, 0.5, duplicate)]


@pytest.mark.parametrize("source", ["poses", "carved"])
def test_free_space_carving_drops_a_neighbour_estimated_in_front_of_where_it_is(standin_library, fast_world, source):
    """Issue 52: the wood block's estimate 4 cm in front of it (towards the camera): planning among the
    estimated poses loses most of the grasps the true scene allows, carving keeps more than twice as many,
    each of them clear of the true block; the target's duplicate detection (a second query of the network
    answering for it, 1 cm off) is never an obstacle; a block really in the way still blocks."""
    obstacles = dataclasses.replace(fast_world.clutter.obstacles, source=source)
    w = GraspWorld(standin_library, dataclasses.replace(fast_world, scene_kind="clutter", gripper="builtin",
                                                        clutter=dataclasses.replace(fast_world.clutter, obstacles=obstacles)))
    try:
        T = None
        counts = {}
        for case, (wood_y, shift) in {"front": (0.13, 0.04), "true": (0.13, 0.0), "in_the_way": (0.09, 0.0)}.items():
            frame, dets = _carving_case(w, wood_y, shift)
            T = w.scene.T_world_obj(0)
            truth, _, _, _ = w.planner.plan(T, 0, obstacles=w.true_obstacles(0))
            got, _, _, _ = w.planner.plan(T, 0, obstacles=w.planner.collision_scene(0, frame, dets, False))
            counts[case] = (len(got), len(truth), set(got.tolist()) <= set(truth.tolist()))
        free = len(w.planner.plan(T, 0)[0])
    finally:
        w.close()
    front, true, in_the_way = counts["front"], counts["true"], counts["in_the_way"]
    assert true[0] >= 0.9 * true[1] and in_the_way[0] <= 0.2 * free  # the real block blocks, in either scene
    if source == "carved":
        assert front[0] >= 0.4 * front[1] and front[2] and in_the_way[2]
    else:
        assert front[0] <= 0.3 * front[1]  # the estimated poses alone: the phantom block refuses most grasps


def test_piles_planned_among_different_scene_models_are_told_apart_in_the_report():
    from benchmark.scenes_report import labelled_by_obstacles

    one = [_record("t6d", "clutter", s, True, obstacles="poses") for s in range(2)]
    assert labelled_by_obstacles(one) == one  # one source: the labels stay
    two = one + [_record("t6d", "clutter", 0, False, obstacles="carved"), _record("t6d", "single", 0, True)]
    labels = [r["estimator"] for r in labelled_by_obstacles(two)]
    assert labels == ["t6d [obstacles=poses]", "t6d [obstacles=poses]", "t6d [obstacles=carved]", "t6d"]
