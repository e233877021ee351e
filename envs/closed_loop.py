"""Closing the loop during the reach: frames re-estimated while the hand moves, with the estimator's
latency in sim time, an optional filter, and re-planning when the target moved.

``LoopConfig`` says how an attempt is driven: ``open`` (the one estimate of the first image,
today's episode) or ``closed`` (a frame of ``camera`` -- ``scene`` or ``wrist`` -- every
``1 / replan_hz`` s of sim time, but never faster than estimates return). An estimate of a frame
taken at sim time t is applied at t + ``latency`` [s]. The first estimate is the first image's
(the scene camera's); the hand waits for it (``latency``) before it moves.

:class:`ClosedLoop` runs one attempt's loop for :class:`envs.grasp_execution.GraspExecutor`: every
control step it takes the frames that are due (``tick``) and gives the grasp the hand is
commanded towards (``goal``). When an applied estimate (or, with ``filter="cv"``, the filtered
pose) moved more than ``replan_threshold`` [m] or ``replan_threshold_deg`` from the pose the grasp
was planned from, the grasp is planned again from it (a *re-plan*; a *grasp switch* when the
best grasp of the set is another one). A target out of view or undetected keeps the last
estimate (``cv``: its prediction). The commanded grasp moves towards a new goal at no more than
``max_goal_speed`` [m/s] and ``max_goal_rate`` [rad/s], so the mocap target never jumps; with a
goal that does not change it is the open loop's to the bit.

Filters (``filter``): ``none`` (the last estimate) or ``cv``: a constant-velocity Kalman filter on
the target's world position (state position and velocity; white-acceleration process noise
``cv_accel_sigma`` [m/s^2]; measurement noise ``cv_meas_sigma`` [m]), its rotation smoothed on SO(3)
(each measurement moves it by ``cv_rot_gain`` of the geodesic towards the measured one). The goal
is then the filter's prediction at the current time, which also bridges the latency.
World frame, metres, seconds of sim time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from envs.errors import EnvConfigError
from envs.robots.wrist_camera import DEFAULT_WRIST_IMAGE, wrist_intrinsics
from sim.pose import Pose

LOOPS = ("open", "closed")
CAMERAS = ("scene", "wrist")
FILTERS = ("none", "cv")
_EPS = 1e-9


@dataclass(frozen=True)
class LoopConfig:
    """How an attempt uses its estimator (module docstring). Rates [Hz], times [s], lengths [m]."""

    loop: str = "open"
    camera: str = "scene"
    wrist_image: str = DEFAULT_WRIST_IMAGE  # the wrist camera's image size (envs.robots.wrist_camera.WRIST_IMAGES)
    replan_hz: float = 10.0
    latency: float = 0.0
    filter: str = "none"
    replan_threshold: float = 0.01
    replan_threshold_deg: float = 10.0
    max_goal_speed: float = 0.3
    max_goal_rate: float = np.pi / 2
    cv_accel_sigma: float = 0.1
    cv_meas_sigma: float = 0.005
    cv_rot_gain: float = 0.5

    def __post_init__(self) -> None:
        if self.loop not in LOOPS:
            raise EnvConfigError(f"loop must be one of {LOOPS}, found {self.loop!r}")
        if self.camera not in CAMERAS:
            raise EnvConfigError(f"camera must be one of {CAMERAS}, found {self.camera!r}")
        wrist_intrinsics(self.wrist_image)  # an unknown size: its one-line error
        if self.filter not in FILTERS:
            raise EnvConfigError(f"filter must be one of {FILTERS}, found {self.filter!r}")
        if not (np.isfinite(self.replan_hz) and self.replan_hz > 0):
            raise EnvConfigError(f"the replan rate must be a finite number > 0 Hz, found {self.replan_hz}")
        if not (np.isfinite(self.latency) and self.latency >= 0):
            raise EnvConfigError(f"the latency must be a finite number >= 0 s, found {self.latency}")
        if self.loop == "open" and (self.camera != "scene" or self.filter != "none"):
            raise EnvConfigError("an open loop sees the scene camera's first image only: the wrist camera and a "
                                 "filter need a closed loop")

    @property
    def closed(self) -> bool:
        return self.loop == "closed"

    @property
    def frame_period(self) -> float:
        """[s] between frames: the replan period, or the latency when estimates take longer."""
        return max(1.0 / self.replan_hz, self.latency)



def _rotvec(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def _exp(w: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def step_towards(current: Pose, target: Pose, max_step: float, max_turn: float) -> Pose:
    """``target`` when it lies within ``max_step`` [m] and ``max_turn`` [rad] of ``current`` (the
    very object), else the pose that far from ``current`` towards it (translation along the
    straight line, rotation along the geodesic): the one rate limit of a closed loop's goal and of
    the executor's command."""
    d = target.t - current.t
    n = float(np.linalg.norm(d))
    t = target.t if n <= max_step else current.t + d * (max_step / n)
    w = _rotvec(current.R.T @ target.R)
    a = float(np.linalg.norm(w))
    R = target.R if a <= max_turn else current.R @ _exp(w * (max_turn / a))
    return target if (t is target.t and R is target.R) else Pose(R, t)


class ConstantVelocityFilter:
    """Kalman filter, state (p, v) [m, m/s] of the target's world position, measurements p at
    their frames' times; rotation smoothed on SO(3) (:class:`LoopConfig`'s ``cv_*``)."""

    def __init__(self, T0: Pose, t0: float, config: LoopConfig) -> None:
        self.cfg = config
        self.x = np.concatenate([T0.t, np.zeros(3)])
        self.P = np.diag([config.cv_meas_sigma ** 2] * 3 + [0.1 ** 2] * 3)
        self.t = float(t0)
        self.R = T0.R.copy()

    def _predicted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        dt = max(float(t) - self.t, 0.0)
        F = np.eye(6)
        F[:3, 3:] = dt * np.eye(3)
        q = self.cfg.cv_accel_sigma ** 2
        Q = np.zeros((6, 6))
        Q[:3, :3] = q * dt ** 4 / 4 * np.eye(3)
        Q[:3, 3:] = Q[3:, :3] = q * dt ** 3 / 2 * np.eye(3)
        Q[3:, 3:] = q * dt ** 2 * np.eye(3)
        return F @ self.x, F @ self.P @ F.T + Q

    def update(self, T: Pose, t: float) -> None:
        """A measured pose of the frame taken at sim time ``t`` (>= the last one's)."""
        x, P = self._predicted(t)
        H = np.hstack([np.eye(3), np.zeros((3, 3))])
        S = H @ P @ H.T + self.cfg.cv_meas_sigma ** 2 * np.eye(3)
        K = P @ H.T @ np.linalg.inv(S)
        self.x = x + K @ (T.t - H @ x)
        self.P = (np.eye(6) - K @ H) @ P
        self.t = max(self.t, float(t))
        self.R = self.R @ _exp(self.cfg.cv_rot_gain * _rotvec(self.R.T @ T.R))

    def pose(self, t: float) -> Pose:
        """The predicted pose at sim time ``t``."""
        x, _ = self._predicted(t)
        return Pose(self.R, x[:3])

    @property
    def velocity(self) -> np.ndarray:
        return self.x[3:].copy()


@dataclass
class AppliedEstimate:
    """One estimate as the loop used it: its frame's time, the time it was applied [s], the
    target's world pose it gave (None: not seen) and the true pose when it was applied."""

    frame_time: float
    apply_time: float
    T_world_obj: Pose | None
    T_world_obj_true: Pose


@dataclass
class LoopTrace:
    """What the loop did: estimates made (the first image's included), re-plans, grasp switches,
    the applied estimates, and the pose of the last plan with the true pose then."""

    n_estimates: int = 1
    n_replans: int = 0
    grasp_switches: int = 0
    applied: list[AppliedEstimate] = field(default_factory=list)
    T_plan: Pose | None = None
    T_plan_true: Pose | None = None


class ClosedLoop:
    """One attempt's loop (module docstring).

    Args:
        config: a closed :class:`LoopConfig`.
        observe: renders the loop's camera now and estimates -> the target's world pose, or None
            when it is out of view or not detected.
        plan: a world pose of the target -> (grasp index, the best grasp's world pose) or None
            when no grasp is feasible.
        truth: the target's true world pose now (for the trace only).
        T_world_obj: the first estimate (the first image's, taken at ``t0``), which the grasp
            ``T_world_grasp`` (index ``grasp_index``) was planned from.
    """

    def __init__(self, config: LoopConfig, observe: Callable[[], Pose | None],
                 plan: Callable[[Pose], tuple[int, Pose] | None], truth: Callable[[], Pose],
                 T_world_obj: Pose, T_world_grasp: Pose, grasp_index: int, t0: float) -> None:
        self.cfg, self._observe, self._plan, self._truth = config, observe, plan, truth
        self.trace = LoopTrace(T_plan=T_world_obj, T_plan_true=truth())
        self._T_plan = T_world_obj
        self._grasp_world = T_world_grasp  # the goal between re-plans (filter none)
        self._T_obj_grasp = T_world_obj.inverse() @ T_world_grasp
        self._index = int(grasp_index)
        self._filter = ConstantVelocityFilter(T_world_obj, t0, config) if config.filter == "cv" else None
        self._cmd = T_world_grasp
        self._pending: list[tuple[float, float, Pose | None]] = [(t0, t0 + config.latency, T_world_obj)]
        self._first_applied = False
        self._next_frame = t0 + config.frame_period

    # -- the loop's clock -------------------------------------------------------------------
    def tick(self, t: float) -> None:
        """Control-step boundary at sim time ``t`` [s]: apply the estimates that have returned,
        then take a frame if one is due (the estimator is free)."""
        while self._pending and t >= self._pending[0][1] - _EPS:
            frame_time, apply_time, T = self._pending.pop(0)
            self._apply(frame_time, t, T)
        if not self._pending and t >= self._next_frame - _EPS:
            self._pending.append((t, t + self.cfg.latency, self._observe()))
            self.trace.n_estimates += 1
            self._next_frame = t + self.cfg.frame_period
            if self.cfg.latency <= _EPS:
                self._apply(t, t, self._pending.pop(0)[2])

    def _apply(self, frame_time: float, t: float, T: Pose | None) -> None:
        self.trace.applied.append(AppliedEstimate(frame_time, t, T, self._truth()))
        first, self._first_applied = not self._first_applied, True
        if first or T is None:
            return  # the first estimate is the one the grasp was planned from; none: keep the last
        if self._filter is not None:
            self._filter.update(T, frame_time)
            T = self._filter.pose(t)
        moved = np.linalg.norm(T.t - self._T_plan.t)
        turned = np.linalg.norm(_rotvec(self._T_plan.R.T @ T.R))
        if moved <= self.cfg.replan_threshold and turned <= np.deg2rad(self.cfg.replan_threshold_deg):
            return
        planned = self._plan(T)
        if planned is None:
            return
        index, T_grasp = planned
        self.trace.n_replans += 1
        self.trace.grasp_switches += int(index != self._index)
        self._index, self._T_plan, self._grasp_world = int(index), T, T_grasp
        self._T_obj_grasp = T.inverse() @ T_grasp
        self.trace.T_plan, self.trace.T_plan_true = T, self._truth()

    # -- the commanded grasp ----------------------------------------------------------------
    def goal_target(self, t: float) -> Pose:
        """Where the grasp should be now: the last plan's grasp, or (``cv``) the filter's predicted
        pose of the target times the planned grasp in its frame."""
        if self._filter is None:
            return self._grasp_world
        return self._filter.pose(t) @ self._T_obj_grasp

    def goal(self, t: float, dt: float) -> Pose:
        """The grasp commanded this control step: :meth:`goal_target`, approached at no more than
        the config's speeds over ``dt`` [s]; unchanged (the same object) when the target is."""
        target, cmd = self.goal_target(t), self._cmd
        if target is cmd or (np.array_equal(target.t, cmd.t) and np.array_equal(target.R, cmd.R)):
            return cmd
        self._cmd = step_towards(cmd, target, self.cfg.max_goal_speed * dt, self.cfg.max_goal_rate * dt)
        return self._cmd
