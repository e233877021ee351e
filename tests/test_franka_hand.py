"""The Franka Hand beside the 2F-85: Menagerie's hand.xml on the floating mount and on the Panda,
its grasp frame (x = closing axis), its opening, the real hand's 70 N per finger, its own grasp sets
and width limit, an oracle lift on both robots, and the one-line answers of the command line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.errors import EnvConfigError
from sim.pose import Pose


def _hand_scene(width: float | None):
    """A compiled model: the floating Franka Hand over a fixed box ``width`` [m] across its closing
    axis at the pinch point (None: nothing), and its handles."""
    import mujoco

    from envs.robots.gripper import FRANKA_HAND_MODEL, GripperHandles, add_floating_gripper, resolve_gripper
    from sim.camera import mat_to_quat_wxyz

    def compiled(T_world_block: Pose | None):
        spec = mujoco.MjSpec()
        add_floating_gripper(spec, Pose(np.eye(3), [0.0, 0.0, 0.5]), resolve_gripper("menagerie", hand="franka_hand"))
        if T_world_block is not None:
            body = spec.worldbody.add_body(name="block", pos=T_world_block.t, quat=mat_to_quat_wxyz(T_world_block.R))
            body.add_geom(name="block", type=mujoco.mjtGeom.mjGEOM_BOX, size=[width / 2, 0.02, 0.02])
        model = spec.compile()
        data = mujoco.MjData(model)
        for j in ("gripper/finger_joint1", "gripper/finger_joint2"):  # open (qpos0 is closed, through the block)
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]] = 0.04
        return model, data, GripperHandles.from_model(model, data, hand=FRANKA_HAND_MODEL)

    model, data, h = compiled(None)
    return (model, data, h) if width is None else compiled(h.T_world_grasp(data))


def _run(model, data, h, ctrl: float, seconds: float, ramp: float = 0.5) -> None:
    """Hold the hand, its control ramped to ``ctrl`` over ``ramp`` [s] (as the executor closes)."""
    import mujoco

    T = h.T_world_grasp(data)
    start, n = float(data.ctrl[h.actuator]), int(seconds / model.opt.timestep)
    for i in range(n):
        data.ctrl[h.actuator] = start + (ctrl - start) * min(1.0, (i + 1) * model.opt.timestep / ramp)
        h.set_target(data, T)
        mujoco.mj_step(model, data)


def test_the_hand_opens_its_80_mm_closes_along_the_grasp_x_axis_and_meets_at_its_stops(menagerie):
    model, data, h = _hand_scene(None)
    _run(model, data, h, h.ctrl_open, 1.0)
    assert h.opening(data) == pytest.approx(0.080, abs=5e-4)
    T = h.T_world_grasp(data)
    pads = [T.inverse().R @ (data.xpos[b] - T.t) for b in h.pad_bodies]
    # the fingers sit on the grasp frame's x axis, either side of the pinch point
    assert abs(pads[0][0] + pads[1][0]) < 1e-4 and abs(pads[0][1]) < 1e-4 and abs(pads[0][0]) > 0.03
    _run(model, data, h, h.ctrl_closed, 1.0)
    assert h.opening(data) < 0.002  # closed on nothing: at the stops, not through them
    _run(model, data, h, h.ctrl_open, 1.0)
    assert h.opening(data) == pytest.approx(0.080, abs=5e-4)  # and open again


@pytest.mark.parametrize("width", [0.02, 0.06])
def test_the_hand_squeezes_the_real_hands_70_n_per_finger_at_any_width(menagerie, width):
    """Menagerie's servo squeezed ~1.5 N per finger on a 60 mm object; the hand's 70 N here."""
    import mujoco

    model, data, h = _hand_scene(width)
    _run(model, data, h, h.ctrl_open, 0.3, ramp=0.01)
    _run(model, data, h, h.ctrl_closed, 1.0)
    block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "block")
    force = np.zeros(6)
    per_pad = [0.0, 0.0]
    for i in range(data.ncon):
        c = data.contact[i]
        if block not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(model, data, i, force)
        other = c.geom2 if c.geom1 == block else c.geom1
        side = list(h.pad_bodies).index(model.geom_bodyid[other])
        per_pad[side] += force[0]
    assert per_pad == pytest.approx([70.0, 70.0], rel=0.05)
    assert h.opening(data) == pytest.approx(width, abs=0.002)


def test_each_gripper_has_its_own_grasp_sets_within_its_stroke(standin_library, fast_grasp_set):
    from envs.grasp_sets import compute_grasp_set, width_limit
    from envs.robots.geometry import FRANKA_HAND, ROBOTIQ_2F85

    obj = standin_library.by_id(2)  # the cracker box stand-in: faces 60 .. 210 mm apart
    franka = compute_grasp_set(obj.mesh, fast_grasp_set, hand=FRANKA_HAND)
    robotiq = compute_grasp_set(obj.mesh, fast_grasp_set, hand=ROBOTIQ_2F85)
    assert franka.hand is FRANKA_HAND and robotiq.hand is ROBOTIQ_2F85
    assert width_limit(fast_grasp_set, FRANKA_HAND) == pytest.approx(0.070)
    assert len(franka) and franka.width.max() <= 0.070 + 1e-9
    assert len(robotiq) and robotiq.width.max() <= 0.075 + 1e-9
    # the rigid hand's pads are shorter and its fingertips do not swing: other grasps
    assert len(franka) != len(robotiq) or not np.allclose(franka.t, robotiq.t)


@pytest.mark.parametrize("robot", ["2f85", "panda"])
def test_the_oracle_lifts_with_the_franka_hand_on_both_robots(menagerie, standin_library, fast_world, robot):
    import gymnasium as gym

    import envs  # noqa: F401

    config = dataclasses.replace(fast_world, robot=robot, gripper_model="franka_hand")
    env = gym.make("t6d/YCBGraspTask-v2", library=standin_library, target_obj_ids=[4], config=config)
    env.reset(seed=0)
    world = env.unwrapped.world
    assert world.gripper.label == "franka_hand (Menagerie)"
    _, reward, terminated, _, info = env.step(0)
    assert terminated and info["outcome"] == "success" and reward == 1.0, info["detail"]
    env.close()


def test_the_franka_hand_has_no_builtin_stand_in_and_a_bad_model_answers_in_one_line():
    from envs.robots.gripper import resolve_gripper
    from envs.world_config import WorldConfig

    with pytest.raises(EnvConfigError, match="no built-in Franka Hand"):
        resolve_gripper("builtin", hand="franka_hand")
    with pytest.raises(EnvConfigError, match="gripper_model must be one of"):
        WorldConfig(gripper_model="robotiq_3f")


@pytest.mark.parametrize("args,message", [
    (("--gripper", "robotiq_3f"), "expected one of 2f85, franka_hand"),
    (("--gripper", "franka_hand", "--gripper-source", "builtin"), "the franka_hand comes from Menagerie"),
])
def test_bad_gripper_values_answer_in_one_line(tmp_path, capsys, args, message):
    from bench_cli import bench_main

    code, _, err = bench_main(tmp_path, capsys, "--objects", "4", "--seeds", "1", "--estimator", "oracle", *args)
    assert code == 2 and message in err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2
