"""One scripted grasp attempt with the gripper (Menagerie's 2F-85 or the built-in parallel jaw, or the
Franka Hand; floating, or on the Panda), traced step by step.

Phases (all driven through ``handles.set_target``: the mocap of the floating gripper, or the
Panda's IK; metres and seconds of simulated time):
``move`` (park -> a point ``approach_start`` behind the grasp, along its approach axis) ->
``pregrasp`` (straight to ``pregrasp_distance`` behind) -> ``approach`` (straight, slowly, to
the grasp) -> ``close`` (ramp the actuator from open to closed over ``close_ramp``, then wait until the
fingers stop) -> ``lift`` (``lift_height`` straight up) -> ``hold`` (``hold_time``).

Outcomes: :class:`envs.outcome.Outcome`. Following the prototype, contacts are
sampled during the lift and hold, not only at the end of closing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from envs.closed_loop import step_towards
from envs.outcome import AfterHold, Outcome, approach_verdict, hold_verdict
from envs.robots.gripper import GripperHandles
from sim.pose import Pose
from sim.scene import over_table
from t6d.metrics import rotation_error_deg

# MuJoCo's warnings that it found the state diverged (and, by default, reset it).
_INSTABILITY_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


def clear_instability_warnings(data) -> None:
    """Zero the counters of MuJoCo's divergence warnings (before a step is checked)."""
    import mujoco

    for name in _INSTABILITY_WARNINGS:
        data.warning[int(getattr(mujoco.mjtWarning, name))].number = 0


def instability_warned(data) -> bool:
    """Whether MuJoCo warned of a diverged state since :func:`clear_instability_warnings`:
    it then resets ``data`` (time back to 0, bodies at their initial poses) and goes on, so
    a finite state after the step proves nothing."""
    import mujoco

    return any(data.warning[int(getattr(mujoco.mjtWarning, name))].number > 0 for name in _INSTABILITY_WARNINGS)


@dataclass(frozen=True)
class GraspExecConfig:
    """Timing and thresholds of one attempt (lengths [m], times [s], angles [rad])."""

    control_dt: float = 0.02  # mocap target update period (substeps = control_dt / timestep)
    move_time: float = 1.0
    approach_start: float = 0.20
    pregrasp_distance: float = 0.10
    pregrasp_time: float = 0.5
    approach_speed: float = 0.10  # [m/s]
    close_ramp: float = 0.5  # the prototype's ramp of ctrl open -> closed
    close_max: float = 1.2  # give up waiting for the fingers to stop after this
    # [m/s] pad-gap speed under which the fingers count as stopped: 0.05 rad/s of the Menagerie
    # 2F-85's driver, whose 0.8 rad span its 85 mm stroke (0.05 x 0.085 / 0.8)
    finger_still: float = 0.0053
    lift_height: float = 0.15
    lift_time: float = 1.0
    hold_time: float = 2.0
    success_height: float = 0.10
    push_tolerance: float = 0.02
    topple_angle: float = np.deg2rad(20.0)
    max_speed: float = 50.0  # [m/s or rad/s] any qvel above this = physics diverged
    sag_gain: float = 0.04  # (per control step; 0.1 oscillated) integral gain of the load-sag compensation during lift and hold
    max_sag_offset: float = 0.1
    # a closed loop's commanded grasp moves at most this fast [m/s, rad/s]: above the open loop's
    # min-jerk peaks (1.875 x ~0.9 m and x pi rad over the 1 s move)
    max_command_speed: float = 2.5
    max_command_rate: float = 8.0


@dataclass
class GraspTrace:
    """What happened during an attempt (world frame). ``phase_end_time`` maps phase -> time [s]."""

    outcome: Outcome
    detail: str = ""
    target_rest_z: float = float("nan")
    target_final_height: float = float("nan")  # above the resting height [m]
    target_push: float = float("nan")  # displacement at the end of the approach [m]
    target_tilt: float = float("nan")  # rotation at the end of the approach [rad]
    closed_on_target: bool = False
    opening_after_close: float = float("nan")  # [m]
    phase_end_time: dict = field(default_factory=dict)
    sim_time: float = 0.0
    T_world_grasp_final: Pose | None = None  # the grasp executed (after any re-planning)
    # the target in the hand (pinch) frame at the end of the approach and with the fingers closed
    T_hand_obj_approach: Pose | None = None
    T_hand_obj_closed: Pose | None = None
    # Among neighbours (every other object): the largest displacement of any of them from its
    # place at the start of the attempt [m], sampled every control step; whether the gripper
    # touched one before closing; how many ended off the table (they were on it at the start).
    neighbour_max_push: float = 0.0
    touched_neighbour: bool = False
    neighbours_off_table: int = 0
    held_instead: tuple[int, ...] = ()  # wrong_object: the instances lifted or held instead of the target


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


def _interp(T0: Pose, T1: Pose, s: float) -> Pose:
    from scipy.spatial.transform import Rotation, Slerp

    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0.R, T1.R])))
    return Pose(slerp([s]).as_matrix()[0], (1 - s) * T0.t + s * T1.t)


def _interp_path(T0: Pose, T1: Pose, n: int) -> list[Pose]:
    """``[_interp(T0, T1, _min_jerk(i / n)) for i in 1..n]`` with one ``Slerp`` evaluated once on
    all n fractions (scipy's rotations are computed element by element, so the poses are the
    same bits; ``tests/test_episode_speed.py`` checks it) instead of building two scipy
    ``Rotation`` objects and a ``Slerp`` every control step."""
    from scipy.spatial.transform import Rotation, Slerp

    s = [_min_jerk(i / n) for i in range(1, n + 1)]
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0.R, T1.R])))
    Rs = slerp(s).as_matrix()
    return [Pose(R, (1 - si) * T0.t + si * T1.t) for R, si in zip(Rs, s)]


def _reach_steps(cfg: GraspExecConfig, floor_approach: bool = True) -> tuple[int, int, int]:
    """Control steps of the reach's ``move``, ``pregrasp`` and ``approach``, each at least one --
    but the approach of an open loop's reach (``floor_approach=False``), which has none when
    ``pregrasp_distance`` rounds to none."""
    dt = cfg.control_dt
    n_approach = int(round(cfg.pregrasp_distance / cfg.approach_speed / dt))
    return (max(1, int(round(cfg.move_time / dt))), max(1, int(round(cfg.pregrasp_time / dt))),
            max(1, n_approach) if floor_approach else n_approach)


def reach_phases(T_start: Pose, goal: Pose, cfg: GraspExecConfig,
                 floor_approach: bool = True) -> tuple[tuple[str, int, Pose, Pose], ...]:
    """The reach as one table, ``(phase, control steps, from, to)``: ``move`` from ``T_start`` to
    ``approach_start`` behind the grasp ``goal`` (along its approach axis, the grasp frame's z),
    ``pregrasp`` to ``pregrasp_distance`` behind, ``approach`` to the goal; each a min-jerk path
    (world frame, metres). The open loop draws it once for its fixed goal, the closed loop every
    control step for the goal it follows, :func:`reach_pose` at a time."""
    def back(dist: float) -> Pose:
        return Pose(goal.R, goal.t - dist * goal.R[:, 2])

    n_move, n_pregrasp, n_approach = _reach_steps(cfg, floor_approach)
    return (("move", n_move, T_start, back(cfg.approach_start)),
            ("pregrasp", n_pregrasp, back(cfg.approach_start), back(cfg.pregrasp_distance)),
            ("approach", n_approach, back(cfg.pregrasp_distance), goal))


def reach_duration(cfg: GraspExecConfig) -> float:
    """[s] of the reach (``move`` + ``pregrasp`` + ``approach``), as :meth:`GraspExecutor.run`
    counts its control steps."""
    return sum(_reach_steps(cfg)) * cfg.control_dt


def reach_pose(T_start: Pose, T_world_grasp: Pose, time: float, cfg: GraspExecConfig) -> Pose:
    """The grasp frame the open loop commands ``time`` [s] after its reach began from
    ``T_start`` towards ``T_world_grasp`` (:func:`reach_phases`); at a control step's time the very
    target :meth:`GraspExecutor.run` sends (``tests/test_wrist_data.py``). Clamped to the reach's
    start and end. The views a wrist camera has on the way
    (``benchmark.training_scenes.BenchWristScenes``)."""
    steps = max(float(time), 0.0) / cfg.control_dt
    for _, n, T0, T1 in reach_phases(T_start, T_world_grasp, cfg):
        if steps <= n:
            return _interp(T0, T1, _min_jerk(steps / n))
        steps -= n
    return T_world_grasp


class _Diverged(Exception):
    """Physics diverged during ``phase`` (a phase of :meth:`GraspExecutor.run`)."""

    def __init__(self, phase: str) -> None:
        super().__init__(phase)
        self.phase = phase


class GraspExecutor:
    """Runs attempts on a compiled scene with the gripper (``GripperHandles`` or ``PandaHandles``).

    Args:
        model, data: the MuJoCo model/data (``sim.scene.Scene.model`` / ``.data``).
        handles: the gripper's ids.
        body_ids: object body ids (index = instance k); geom_instance: (ngeom,) instance or -1.
        config: timing and thresholds.
        on_control_step: called after every control step (e.g. to grab video frames).

    Each straight move is interpolated once for all its control steps (:func:`_interp_path`, the
    poses of one scipy ``Slerp`` per step to the bit), and the last move's poses are reused when
    the next move is the same (the 100 one-step hold moves).
    """

    def __init__(self, model, data, handles: GripperHandles, body_ids, geom_instance: np.ndarray,
                 config: GraspExecConfig = GraspExecConfig(),
                 on_control_step: Callable[[], None] | None = None) -> None:
        self._last_path: tuple[tuple, list[Pose]] | None = None
        self.m, self.d, self.h = model, data, handles
        self.body_ids = tuple(body_ids)
        self.geom_instance = geom_instance
        self.cfg = config
        self.on_control_step = on_control_step
        self.nsub = max(1, int(round(config.control_dt / model.opt.timestep)))
        self._pad_mask = np.zeros(model.nbody, dtype=bool)
        self._pad_mask[list(handles.pad_bodies)] = True
        self._neighbours: list[int] = []  # body ids of the objects other than the target (set by run)
        self._neighbour_rest = np.zeros((0, 3))
        self._neighbour_max_push = 0.0
        self._watch_touch = False  # before closing: note a gripper contact with a neighbour
        self._touched_neighbour = False
        self._motion = None  # envs.motion.MotionDriver of the running attempt
        # A moving target: its pose and the belt's travel when the gripper first touched it (the
        # push and the tilt are measured from there, less what the belt carried it since).
        self._touch_ref: tuple[Pose, np.ndarray] | None = None

    # -- low level -----------------------------------------------------------------------
    def _target(self, T_from: Pose, T_to: Pose, i: int, n: int) -> Pose:
        """The mocap target of control step ``i`` of ``n`` of the min-jerk move ``T_from -> T_to``."""
        key = (T_from.R.tobytes(), T_from.t.tobytes(), T_to.R.tobytes(), T_to.t.tobytes(), n)
        if self._last_path is None or self._last_path[0] != key:
            self._last_path = (key, _interp_path(T_from, T_to, n))
        return self._last_path[1][i - 1]

    def _step(self) -> bool:
        """One control step; False when physics diverged."""
        import mujoco

        clear_instability_warnings(self.d)
        mujoco.mj_step(self.m, self.d, nstep=self.nsub)
        if instability_warned(self.d):
            return False
        if self._motion is not None:
            self._motion.tick()
            if self._touch_ref is None and self._watch_touch and self._target_k in self._any_gripper_touch():
                self._touch_ref = (self._obj_pose(self._target_k), self._motion.carried())
        if self._neighbours:
            push = np.linalg.norm(self.d.xpos[self._neighbours] - self._neighbour_rest, axis=1).max()
            self._neighbour_max_push = max(self._neighbour_max_push, float(push))
            if self._watch_touch and not self._touched_neighbour:
                self._touched_neighbour = bool(self._any_gripper_touch() - {self._target_k})
        if self.on_control_step is not None:
            self.on_control_step()
        return self.physics_ok()

    def physics_ok(self) -> bool:
        """Finite positions and velocities, all speeds below ``max_speed``."""
        d = self.d
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return False
        return float(np.abs(d.qvel).max(initial=0.0)) <= self.cfg.max_speed

    def _move(self, T_from: Pose, T_to: Pose, duration: float, ctrl: float | None = None,
              compensate: bool = False) -> bool:
        """Min-jerk mocap path ``T_from -> T_to``. With ``compensate``, an integral term on the
        position error cancels the soft weld's sag under a held load (~6 cm for 1.1 kg)."""
        n = max(1, int(round(duration / self.cfg.control_dt)))
        for i in range(1, n + 1):
            T = self._target(T_from, T_to, i, n)
            if compensate:
                self._offset += self.cfg.sag_gain * (T.t - self.h.T_world_grasp(self.d).t)
                self._offset = np.clip(self._offset, -self.cfg.max_sag_offset, self.cfg.max_sag_offset)
                T = Pose(T.R, T.t + self._offset)
            self.h.set_target(self.d, T)
            if ctrl is not None:
                self.d.ctrl[self.h.actuator] = ctrl
            if not self._step():
                return False
        return True

    def _touched_by(self, bodies: np.ndarray) -> set[int]:
        """Object instances in contact with a body flagged in ``bodies`` (bool (nbody,))."""
        m, d = self.m, self.d
        touched: set[int] = set()
        for i in range(d.ncon):
            c = d.contact[i]
            s1, s2 = bodies[m.geom_bodyid[c.geom1]], bodies[m.geom_bodyid[c.geom2]]
            if s1 != s2:
                other = c.geom2 if s1 else c.geom1
                k = int(self.geom_instance[other]) if other < len(self.geom_instance) else -1
                if k >= 0:
                    touched.add(k)
        return touched

    def _pad_touch(self) -> set[int]:
        """Object instances touched by either pad."""
        return self._touched_by(self._pad_mask)

    def _any_gripper_touch(self) -> set[int]:
        """Instances touched by any gripper geom."""
        return self._touched_by(self.h.gripper_bodies)

    static_bodies: tuple[int, ...] = (0,)  # the world's own body (table, floor, walls) and fixtures (a tray)

    def _touches_static(self, bodies: np.ndarray) -> int | None:
        """The static body (:attr:`static_bodies`) a body flagged in ``bodies`` (bool (nbody,))
        touches, or None."""
        m, d = self.m, self.d
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if bodies[b1] and b2 in self.static_bodies:
                return b2
            if bodies[b2] and b1 in self.static_bodies:
                return b1
        return None

    def _obj_pose(self, k: int) -> Pose:
        b = self.body_ids[k]
        return Pose(self.d.xmat[b].reshape(3, 3).copy(), self.d.xpos[b].copy())

    # -- one attempt ---------------------------------------------------------------------
    def run(self, target: int, T_world_grasp: Pose, loop=None, start_delay: float = 0.0,
            motion=None) -> GraspTrace:
        """Execute one grasp of instance ``target`` at ``T_world_grasp`` (computed from the
        estimate); ground truth (object poses) is read only to classify the outcome.

        ``loop`` (an ``envs.closed_loop.ClosedLoop``): during move, pregrasp, approach and close
        the hand follows the loop's goal (each phase's path drawn towards it, every control
        step) while the loop takes its frames; None: the open loop's fixed paths.
        ``start_delay`` [s]: the hand waits this long at its start before it moves (the first
        estimate's latency). ``motion`` (an ``envs.motion.MotionDriver``): started now (the
        first image), ticked every control step.

        The phases, in order: wait, reach (move, pregrasp, approach), the approach's verdict
        (``envs.outcome.approach_verdict``), close, lift and hold (``hold_verdict``); physics
        diverging in any of them ends the attempt as ``unstable``, naming the phase."""
        d = self.d
        t0 = float(d.time)
        self._motion = motion
        if motion is not None:
            motion.start()
        rest = self._obj_pose(target)
        # Heights are those of the centres of mass (``xipos``): an object hanging rotated in the
        # grasp has been lifted even if its model origin swung down.
        heights0 = np.array([d.xipos[b][2] for b in self.body_ids])
        trace = GraspTrace(outcome=Outcome.UNSTABLE, target_rest_z=float(heights0[target]))
        self._target_k = target
        self._touch_ref = None
        self._neighbours = [b for k, b in enumerate(self.body_ids) if k != target]
        self._neighbour_rest = d.xpos[self._neighbours].copy()
        on_table = self._on_table()
        self._watch_touch = True
        try:
            T_now = self._wait(start_delay, loop, t0)
            trace.T_world_grasp_final = self._reach(T_now, T_world_grasp, loop, t0, trace)
            trace.phase_end_time["approach"] = float(d.time) - t0
            verdict = self._approach_verdict(target, rest, motion, trace)
            if verdict is None:
                closed_on_other = self._close(target, loop, t0, trace)
                end = self._lift_and_hold(target, heights0, closed_on_other, t0, trace)
                trace.outcome, detail, trace.held_instead = hold_verdict(end, self.cfg.success_height)
                trace.detail = detail or trace.detail
            else:
                trace.outcome, trace.detail = verdict
                trace.sim_time = float(d.time) - t0
        except _Diverged as e:
            trace.outcome, trace.detail = Outcome.UNSTABLE, f"physics diverged during {e.phase}"
            trace.sim_time = float(d.time) - t0 if np.isfinite(d.time) else float("nan")
        self._neighbour_trace(trace, on_table)
        return trace

    def _wait(self, start_delay: float, loop, t0: float) -> Pose:
        """The hand open at its start for ``start_delay`` [s] (the loop's clock ticking); its pose."""
        cfg, d, h = self.cfg, self.d, self.h
        T_now = h.T_world_grasp(d)
        d.ctrl[h.actuator] = h.ctrl_open
        for _ in range(int(round(start_delay / cfg.control_dt))):
            if loop is not None:
                loop.tick(float(d.time) - t0)
            h.set_target(d, T_now)
            self._checked_step("wait")
        return T_now

    def _reach(self, T_now: Pose, T_world_grasp: Pose, loop, t0: float, trace: GraspTrace) -> Pose:
        """Move, pregrasp and approach (:func:`reach_phases`), each control step: the open loop's path
        to its fixed ``T_world_grasp`` (drawn once, commanded as it is), or the closed loop's clock
        ticked and the path redrawn towards its current goal (commanded within the rate limits,
        :meth:`_command_towards`). The grasp pose reached."""
        cfg, d = self.cfg, self.d
        self._command = T_now

        def goal() -> Pose:
            if loop is None:
                return T_world_grasp
            loop.tick(float(d.time) - t0)
            return loop.goal(float(d.time) - t0, cfg.control_dt)

        for p, (name, n, _, _) in enumerate(reach_phases(T_now, T_world_grasp, cfg, floor_approach=loop is not None)):
            for i in range(1, n + 1):
                _, _, T_from, T_to = reach_phases(T_now, goal(), cfg)[p]
                if loop is None:
                    self.h.set_target(d, self._target(T_from, T_to, i, n))
                else:
                    self._command_towards(_interp(T_from, T_to, _min_jerk(i / n)))
                if name == "move":
                    d.ctrl[self.h.actuator] = self.h.ctrl_open
                self._checked_step(name)
            if name == "pregrasp":
                trace.phase_end_time["pregrasp"] = float(d.time) - t0
        return T_world_grasp if loop is None else loop.goal(float(d.time) - t0, cfg.control_dt)

    def _approach_verdict(self, target: int, rest: Pose, motion, trace: GraspTrace):
        """How far the approach pushed and tilted the target (a moving target: since the first touch,
        less what the belt carried it), and the verdict that ends the attempt there, or None."""
        cfg = self.cfg
        now = self._obj_pose(target)
        if motion is None:
            trace.target_push = float(np.linalg.norm(now.t - rest.t))
            trace.target_tilt = float(np.deg2rad(rotation_error_deg(now.R, rest.R)))
        elif self._touch_ref is None:  # it moved (or rolled), but the gripper has not touched it
            trace.target_push, trace.target_tilt = 0.0, 0.0
        else:  # from the first touch on, less what the belt carried it since
            ref, carried_ref = self._touch_ref
            trace.target_push = float(np.linalg.norm((now.t - ref.t) - (motion.carried() - carried_ref)))
            trace.target_tilt = float(np.deg2rad(rotation_error_deg(now.R, ref.R)))
        self._watch_touch = False
        return approach_verdict(trace.target_push, trace.target_tilt, cfg.push_tolerance, cfg.topple_angle,
                                self._touched_neighbour)

    def _close(self, target: int, loop, t0: float, trace: GraspTrace) -> bool:
        """Close: ramp, then wait for the fingers to stop. Whether the pads closed on another object."""
        cfg, d, h = self.cfg, self.d, self.h
        trace.T_hand_obj_approach = h.T_world_grasp(d).inverse() @ self._obj_pose(target)
        n_ramp = max(1, int(round(cfg.close_ramp / cfg.control_dt)))
        for i in range(1, n_ramp + 1):
            d.ctrl[h.actuator] = h.ctrl_open + (h.ctrl_closed - h.ctrl_open) * i / n_ramp
            self._follow(loop, t0)
            self._checked_step("close")
        waited = 0.0
        prev = h.opening(d)
        while waited < cfg.close_max - cfg.close_ramp:
            self._follow(loop, t0)
            self._checked_step("close")
            waited += cfg.control_dt
            cur = h.opening(d)
            if abs(cur - prev) / cfg.control_dt < cfg.finger_still and waited >= 0.1:
                break
            prev = cur
        trace.phase_end_time["close"] = float(d.time) - t0
        trace.opening_after_close = h.opening(d)
        trace.T_hand_obj_closed = h.T_world_grasp(d).inverse() @ self._obj_pose(target)
        touched = self._pad_touch()
        trace.closed_on_target = target in touched
        return bool(touched - {target})

    def _lift_and_hold(self, target: int, heights0: np.ndarray, closed_on_other: bool, t0: float,
                       trace: GraspTrace) -> AfterHold:
        """Lift and hold, sampling contacts; what the hold verdict reads."""
        cfg, d, h = self.cfg, self.d, self.h
        T_grip = h.T_world_grasp(d)
        T_lift = Pose(T_grip.R, T_grip.t + np.array([0.0, 0.0, cfg.lift_height]))
        held_steps = 0
        steps = 0
        self._offset = np.zeros(3)
        if not self._move(T_grip, T_lift, cfg.lift_time, compensate=True):
            raise _Diverged("lift")
        trace.phase_end_time["lift"] = float(d.time) - t0
        n_hold = max(1, int(round(cfg.hold_time / cfg.control_dt)))
        ever_held_target = trace.closed_on_target
        T_hold = Pose(T_lift.R, T_lift.t)
        for _ in range(n_hold):
            if not self._move(T_hold, T_hold, cfg.control_dt, compensate=True):
                raise _Diverged("hold")
            touched = self._pad_touch()
            steps += 1
            if target in touched:
                held_steps += 1
                ever_held_target = True
        trace.phase_end_time["hold"] = float(d.time) - t0
        trace.sim_time = float(d.time) - t0
        self._T_hold = T_hold  # the hold's command (without the sag offset): where a place starts
        height = float(d.xipos[self.body_ids[target]][2] - heights0[target])
        trace.target_final_height = height
        touched_end = self._pad_touch()
        lifted = np.array([d.xipos[b][2] for b in self.body_ids]) - heights0 >= cfg.success_height
        return AfterHold(target=target, height=height, target_in_gripper=target in (touched_end | self._any_gripper_touch()),
                         pads_touch_at_end=frozenset(touched_end), lifted=tuple(int(k) for k in np.flatnonzero(lifted)),
                         closed_on_target=trace.closed_on_target, closed_on_other=closed_on_other,
                         ever_held_target=ever_held_target, held_steps=held_steps, steps=steps,
                         opening_after_close=trace.opening_after_close)

    def _checked_step(self, phase: str) -> None:
        """One control step; :class:`_Diverged` naming ``phase`` when physics diverged."""
        if not self._step():
            raise _Diverged(phase)

    def _follow(self, loop, t0: float) -> None:
        """Closing in a closed loop: the hand keeps following the loop's goal."""
        if loop is not None:
            loop.tick(float(self.d.time) - t0)
            self._command_towards(loop.goal(float(self.d.time) - t0, self.cfg.control_dt))

    def _command_towards(self, T: Pose) -> None:
        """Command the hand to ``T``, or as far towards it from the last command as
        ``max_command_speed`` / ``max_command_rate`` allow in one control step: a closed loop's
        paths are redrawn every step (a slerp towards a goal that turned past the antipode flips
        to the other way round), and the command must never jump. The open loop's paths and a
        closed loop with a goal that does not move stay within the bounds: commanded as they are."""
        cfg = self.cfg
        self._command = step_towards(self._command, T, cfg.max_command_speed * cfg.control_dt,
                                     cfg.max_command_rate * cfg.control_dt)
        self.h.set_target(self.d, self._command)

    def _on_table(self) -> np.ndarray:
        """(n_neighbours,) bool: which neighbours' centres of mass are over the table, above its top
        (the geom ``table_top`` of ``sim.scene``)."""
        if not self._neighbours:
            return np.zeros(0, dtype=bool)
        import mujoco

        g = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
        if g < 0:
            return np.ones(len(self._neighbours), dtype=bool)
        hx, hy, hz = self.m.geom_size[g]
        return over_table(self.d.xipos[self._neighbours], (hx, hy), self.d.geom_xpos[g][2] + hz)

    def _neighbour_trace(self, trace: GraspTrace, on_table_before: np.ndarray) -> None:
        """Fill the trace's neighbour fields at the end of an attempt."""
        trace.neighbour_max_push = self._neighbour_max_push
        trace.touched_neighbour = self._touched_neighbour
        trace.neighbours_off_table = int((on_table_before & ~self._on_table()).sum())
