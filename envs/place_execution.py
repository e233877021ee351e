"""Placing a picked object at a goal pose (``--task place``): the pick's phases, then carry, lower,
release, retreat and settle, traced step by step.

The robot places from its belief. It grasped at ``T_world_grasp`` believing the object was at
its estimate, so it holds it at ``T_obj_grasp = T_world_obj_est^-1 @ T_world_grasp`` as far as
it knows, and puts the hand where that grasp is on the goal: ``T_goal @ T_obj_grasp``. The pose
error carries into the placement as on a real arm (the fingers' re-centring while closing takes
part of it out, as it would).

Phases after the hold (``envs.place_goal.PlaceConfig``, metres, seconds of sim time): ``carry``
(to ``carry_height`` above the goal's grasp, the load's sag compensated as in the lift),
``lower`` (fast, to ``lower_clearance`` above it), ``hover`` (there, while the load's swing on
the soft weld dies down: it would read as a force), ``descend`` (at ``place_speed``, the
compensation frozen, until what the robot senses of a push from below grows: the floating
mount's hand lagging its command upwards (the weld's spring), the Panda's joint-torque estimate of
the force at its hand (``GripperHandles.contact_signal``); or ``max_overtravel`` below the
believed contact: the commanded height's stop), ``release`` (the command held where the
hand is, the fingers opened), ``retreat`` (back along the approach axis), ``settle``. What the
robot senses never includes the object's contacts; the scoring reads the truth
(``envs.outcome.place_verdict``, ``envs.place_goal.place_errors``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from envs.grasp_execution import GraspExecutor, GraspTrace, _Diverged
from envs.outcome import AfterPlace, Outcome, place_verdict
from envs.place_goal import PlaceConfig, PlaceErrors, PlaceGoal, place_errors
from sim.pose import Pose

_UP = np.array([0.0, 0.0, 1.0])


@dataclass
class PlaceTrace:
    """What a place did: its ``outcome`` and ``detail``; how contact was sensed (``"force"`` or
    ``"height"``: the commanded stop); the target's lowest point above the table at the release
    [m]; the final ``errors`` to the goal; the in-hand ``slip`` [m] (the target's displacement in
    the hand frame from the fingers closed to the release) and the ``recentre`` [m] (its
    displacement in the hand frame while the fingers closed); the final pose; sim time of the
    place phases [s]."""

    outcome: Outcome
    detail: str
    contact: str
    release_height: float
    errors: PlaceErrors
    slip: float
    recentre: float
    T_world_obj_final: Pose
    sim_time: float


class PlaceExecutor(GraspExecutor):
    """A :class:`GraspExecutor` whose successful picks go on to place (see the module docstring)."""

    def run_place(self, target: int, T_world_grasp: Pose, believed: Callable[[], Pose], goal: PlaceGoal,
                  config: PlaceConfig, points: np.ndarray, table_top_z: float, loop=None,
                  start_delay: float = 0.0) -> tuple[GraspTrace, PlaceTrace | None]:
        """The pick of instance ``target`` at ``T_world_grasp`` (:meth:`GraspExecutor.run`) and, when
        it succeeded, the place at ``goal`` of the object as the robot believes it holds it:
        ``believed()`` is the world pose the executed grasp was planned from (an open loop's estimate,
        a closed loop's last), read after the pick. ``points``: the target's model points [m] (its
        lowest point at the release); ``table_top_z`` [m]. A failed pick has no place trace."""
        trace = self.run(target, T_world_grasp, loop=loop, start_delay=start_delay)
        if trace.outcome != Outcome.SUCCESS:
            return trace, None
        T_obj_grasp = believed().inverse() @ trace.T_world_grasp_final
        t0 = float(self.d.time)
        try:
            place = self._place(target, goal.T_world_obj @ T_obj_grasp, goal, config, points, table_top_z, trace)
        except _Diverged as e:
            trace.outcome, trace.detail = Outcome.UNSTABLE, f"physics diverged during {e.phase}"
            return trace, None
        place.sim_time = float(self.d.time) - t0
        trace.sim_time += place.sim_time
        return trace, place

    def _place(self, target: int, T_goal_grasp: Pose, goal: PlaceGoal, cfg: PlaceConfig, points: np.ndarray,
               table_top_z: float, trace: GraspTrace) -> PlaceTrace:
        d, h = self.d, self.h
        watch = _Watch(self, target)
        T_carry = Pose(T_goal_grasp.R, T_goal_grasp.t + cfg.carry_height * _UP)
        T_pre = Pose(T_goal_grasp.R, T_goal_grasp.t + cfg.lower_clearance * _UP)
        for name, T_from, T_to, duration in (("carry", self._T_hold, T_carry, cfg.carry_time),
                                             ("lower", T_carry, T_pre, cfg.lower_time),
                                             ("hover", T_pre, T_pre, cfg.hover_time)):
            n = max(1, int(round(duration / self.cfg.control_dt)))
            for i in range(1, n + 1):
                self._compensated_command(self._target(T_from, T_to, i, n))
                self._hold_closed(name)
                watch.look()
        contact = self._descend(T_pre, cfg, watch)
        T_hand_obj = h.T_world_grasp(d).inverse() @ self._obj_pose(target)
        slip = float(np.linalg.norm(T_hand_obj.t - trace.T_hand_obj_closed.t))
        lowest = float((points @ self._obj_pose(target).R.T + self._obj_pose(target).t)[:, 2].min())
        self._release_and_retreat(cfg)
        T_final = self._obj_pose(target)
        errors = place_errors(T_final, goal)
        c = T_final.R @ goal.centre + T_final.t
        on_table = bool(c[2] > table_top_z - 0.02 and lowest > table_top_z - 0.05)
        verdict = place_verdict(AfterPlace(watch.lost, watch.collided_with is not None, watch.collided_with or "",
                                           lowest - table_top_z, on_table, errors.tilt_deg),
                                cfg.drop_height, cfg.topple_deg)
        recentre = float(np.linalg.norm(trace.T_hand_obj_closed.t - trace.T_hand_obj_approach.t))
        return PlaceTrace(verdict[0], verdict[1], contact, lowest - table_top_z, errors, slip, recentre, T_final, 0.0)

    def _compensated_command(self, T: Pose) -> None:
        """Command ``T`` with the load's sag compensation the hold converged to (held fixed: the load
        does not change while carried, and integrating on would swing the load on the soft weld)."""
        self.h.set_target(self.d, Pose(T.R, T.t + self._offset))

    def _hold_closed(self, phase: str) -> None:
        self.d.ctrl[self.h.actuator] = self.h.ctrl_closed
        self._checked_step(phase)

    def _descend(self, T_pre: Pose, cfg: PlaceConfig, watch: _Watch) -> str:
        """Lower at ``place_speed`` from ``T_pre`` (the compensation frozen) until the robot's own
        contact signal (``GripperHandles.contact_signal``) has grown by its ``contact_rise`` over
        the last ``contact_window`` s ("force": a steady lag or load at a steady speed does not
        grow), or the command is ``max_overtravel`` below the believed contact ("height")."""
        d, h = self.d, self.h
        dz = cfg.place_speed * self.cfg.control_dt
        travel = cfg.lower_clearance + cfg.max_overtravel
        window = max(1, int(round(cfg.contact_window / self.cfg.control_dt)))
        sensed: list[float] = []
        self.descent_signal = sensed  # what the robot sensed, for the tests and plots
        for i in range(1, int(np.ceil(travel / dz)) + 1):
            T = Pose(T_pre.R, T_pre.t - min(i * dz, travel) * _UP)
            h.set_target(d, Pose(T.R, T.t + self._offset))
            self._hold_closed("descend")
            watch.look()
            sensed.append(h.contact_signal(self.m, d, T))
            if len(sensed) > window and sensed[-1] - sensed[-1 - window] > h.contact_rise(cfg):
                return "force"
        return "height"

    def _release_and_retreat(self, cfg: PlaceConfig) -> None:
        """Hold the hand where it is, open the fingers, back off along the approach axis, wait."""
        d, h, c = self.d, self.h, self.cfg
        T_here = h.T_world_grasp(d)
        n = max(1, int(round(cfg.release_time / c.control_dt)))
        for i in range(1, n + 1):
            h.set_target(d, T_here)
            d.ctrl[h.actuator] = h.ctrl_closed + (h.ctrl_open - h.ctrl_closed) * i / n
            self._checked_step("release")
        T_back = Pose(T_here.R, T_here.t - cfg.retreat * T_here.R[:, 2])  # the approach axis is the grasp's z
        if not self._move(T_here, T_back, cfg.retreat_time, ctrl=h.ctrl_open):
            raise _Diverged("retreat")
        for _ in range(max(1, int(round(cfg.settle_time / c.control_dt)))):
            h.set_target(d, T_back)
            self._checked_step("settle")


class _Watch:
    """The truth during the carry and the descent, for the scoring only: whether the target left the
    pads before it touched down (``lost``), and what the gripper touched before that, other than the
    target (``collided_with``: "the table", "the tray" or "object k", the scene's instance k)."""

    def __init__(self, ex: PlaceExecutor, target: int) -> None:
        self.ex, self.target = ex, target
        self.lost, self.collided_with = False, None
        self._down = False
        self._out_steps = 0
        self._target_mask = np.zeros(ex.m.nbody, dtype=bool)
        self._target_mask[ex.body_ids[target]] = True

    def look(self) -> None:
        ex = self.ex
        if self._down:
            return
        self._down = ex._touches_static(self._target_mask) is not None
        if self._down:
            return
        self._out_steps = 0 if self.target in ex._pad_touch() else self._out_steps + 1
        self.lost = self.lost or self._out_steps >= 5  # 0.1 s with neither pad on it
        if self.collided_with is None:
            others = ex._any_gripper_touch() - {self.target}
            if others:
                self.collided_with = f"object {min(others)}"
            elif (hit := ex._touches_static(ex.h.gripper_bodies)) is not None:
                self.collided_with = "the table" if hit == 0 else "the tray"
