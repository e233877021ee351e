"""How a grasp attempt ends, in one place: the outcome classes, the low-level env's state
before one, and the info key that says whether an episode succeeded.

Outcomes (exactly one per attempt, :data:`OUTCOMES`; set by ``envs.grasp_execution`` unless
said otherwise): ``success`` (target's centre of mass >=
``success_height`` above its resting height at the end of the hold and touched by a pad), ``missed`` (closed on
nothing), ``wrong_object`` (closed on / lifted another object, not the target), ``slipped``
(held the target after closing, lost it during lift or hold), ``collision`` (target pushed
> ``push_tolerance`` or tilted > ``topple_angle`` before closing), ``no_detection`` (set by the
caller when the estimator gave no pose for the target), ``invalid_estimate`` (set by the
caller when the pose given is non-finite or not a rotation, ``t6d.detection.pose_problem``:
nothing is executed), ``unstable`` (NaN or exploding velocities, or a MuJoCo instability
warning: the attempt stops there, never raises), ``estimator_error`` (set by the benchmark,
``benchmark.record``, when the estimator raised -- a served estimator that is gone -- so the
run goes on; the task env itself lets the exception through).

A place (``envs.place_goal``, ``envs.place_execution``) that follows a successful pick ends in
``placed`` (at rest in the goal's stable pose; how far from the goal is its errors', not its
outcome), ``toppled`` (at rest tilted more than ``topple_deg`` from it), ``dropped`` (released or
lost above the table, or off it) or ``collision`` (the gripper touched the table or another
object before the target touched down): :func:`place_verdict`. A failed pick keeps its outcome.

``grasp_infeasible`` (set by the caller): the fixed grasp policy's one grasp -- the grasp a
database would hold for this object and resting pose, planned from the true pose -- fails a
planning rule at the estimated pose (below the table, from below, into a neighbour, out of reach),
or the true pose has none; nothing is executed, and no other grasp is tried in its place.

``"running"`` (:data:`RUNNING`) is no outcome: it is ``info["outcome"]`` of the low-level env
(``t6d/YCBGrasp-v0``) while its episode goes on. Both envs report success as
``info["is_success"]`` (:data:`SUCCESS_INFO_KEY`, the key Gymnasium's and Stable-Baselines3's
wrappers read).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from sim.units import m_to_mm


class Outcome(enum.StrEnum):
    """How a grasp attempt ended (exactly one per attempt); members are their strings, so
    ``info["outcome"] == "success"`` and records hold plain strings."""

    SUCCESS = "success"
    MISSED = "missed"
    WRONG_OBJECT = "wrong_object"
    SLIPPED = "slipped"
    COLLISION = "collision"
    NO_DETECTION = "no_detection"
    INVALID_ESTIMATE = "invalid_estimate"
    UNSTABLE = "unstable"
    ESTIMATOR_ERROR = "estimator_error"
    PLACED = "placed"
    TOPPLED = "toppled"
    DROPPED = "dropped"
    GRASP_INFEASIBLE = "grasp_infeasible"


OUTCOMES: tuple[str, ...] = tuple(o.value for o in Outcome)
# the outcomes only a place ends in (``collision`` is a pick's too)
PLACE_OUTCOMES: tuple[str, ...] = (Outcome.PLACED.value, Outcome.TOPPLED.value, Outcome.DROPPED.value)
# the outcomes only some tasks or grasp policies end in: the report shows them where they occur
TASK_OUTCOMES: tuple[str, ...] = PLACE_OUTCOMES + (Outcome.GRASP_INFEASIBLE.value,)

# ``info["outcome"]`` of ``t6d/YCBGrasp-v0`` before its attempt has ended (not an outcome).
RUNNING = "running"
# The info key both envs report success under.
SUCCESS_INFO_KEY = "is_success"


# -- the rules ------------------------------------------------------------------------------
# Pure functions of what the attempt measured, so the rules can be read and tested apart from the
# simulation that measures (envs.grasp_execution.GraspExecutor.run).
def approach_verdict(push: float, tilt: float, push_tolerance: float, topple_angle: float,
                     touched_neighbour: bool = False) -> tuple[Outcome, str] | None:
    """``collision`` and its detail when the target was pushed more than ``push_tolerance`` [m]
    or tilted more than ``topple_angle`` [rad] by the end of the approach (``push``, ``tilt``);
    None when the attempt goes on to close."""
    if not (push > push_tolerance or tilt > topple_angle):
        return None
    detail = f"target pushed {float(m_to_mm(push)):.0f} mm, tilted {math.degrees(tilt):.0f} deg"
    return Outcome.COLLISION, detail + (" (the gripper hit a neighbour first)" if touched_neighbour else "")


@dataclass(frozen=True)
class AfterHold:
    """What an attempt that closed and lifted measured at the end of its hold (instances are the
    scene's object indices; heights of centres of mass [m]; the opening [m])."""

    target: int
    height: float  # the target's above its resting height
    target_in_gripper: bool  # a pad or any other part of the gripper touches the target at the end
    pads_touch_at_end: frozenset[int]  # what the pads touch at the end
    lifted: tuple[int, ...]  # the instances at least the success height above their rest
    closed_on_target: bool  # the pads touched the target when the fingers had closed
    closed_on_other: bool  # ... and something else
    ever_held_target: bool  # the pads touched the target at closing or at some hold step
    held_steps: int  # hold steps with the target between the pads, of ``steps``
    steps: int
    opening_after_close: float


def hold_verdict(h: AfterHold, success_height: float) -> tuple[Outcome, str, tuple[int, ...]]:
    """``(outcome, detail, held_instead)`` of an attempt that lifted: ``success`` (the target
    ``success_height`` up and in the gripper), else ``wrong_object`` (the pads closed on something
    else alone, or another object was lifted; ``held_instead`` names them), else ``slipped`` (it held
    the target at some point), else ``missed``."""
    if h.height >= success_height and h.target_in_gripper:
        return Outcome.SUCCESS, "", ()
    others_lifted = {k for k in h.lifted if k != h.target}
    if (h.closed_on_other and not h.closed_on_target) or others_lifted:
        others_held = h.pads_touch_at_end - {h.target}
        return Outcome.WRONG_OBJECT, f"held {sorted(others_held)}", tuple(sorted(others_held | others_lifted))
    if h.ever_held_target:
        return (Outcome.SLIPPED, f"target {float(m_to_mm(h.height)):.0f} mm above rest at the end, held "
                f"{h.held_steps}/{h.steps} hold steps", ())
    return Outcome.MISSED, f"closed to {float(m_to_mm(h.opening_after_close)):.0f} mm on nothing", ()


@dataclass(frozen=True)
class AfterPlace:
    """What a place measured (``envs.place_execution``): whether the target left the pads
    before contact was sensed (``lost_before_contact``), the gripper touched anything but the
    target first (``gripper_collided``, naming it in ``collided_with``), the target's lowest
    point above the table at the release [m], whether it ended on the table, its final tilt
    from the goal's up direction [deg]."""

    lost_before_contact: bool
    gripper_collided: bool
    collided_with: str
    release_height: float
    on_table: bool
    tilt_deg: float


def place_verdict(p: AfterPlace, drop_height: float, topple_deg: float) -> tuple[Outcome, str]:
    """``(outcome, detail)`` of a place: ``collision`` first (it decides what followed), then
    ``dropped``, ``toppled``, else ``placed``."""
    if p.gripper_collided:
        return Outcome.COLLISION, f"the gripper touched {p.collided_with} while placing"
    if p.lost_before_contact or not p.on_table or p.release_height > drop_height:
        where = "lost before it touched down" if p.lost_before_contact else (
            "ended off the table" if not p.on_table else f"released {float(m_to_mm(p.release_height)):.0f} mm "
                                                          "above the table")
        return Outcome.DROPPED, where
    if p.tilt_deg > topple_deg:
        return Outcome.TOPPLED, f"came to rest tilted {p.tilt_deg:.0f} deg from the goal's stable pose"
    return Outcome.PLACED, ""
