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

``"running"`` (:data:`RUNNING`) is no outcome: it is ``info["outcome"]`` of the low-level env
(``t6d/YCBGrasp-v0``) while its episode goes on. Both envs report success as
``info["is_success"]`` (:data:`SUCCESS_INFO_KEY`, the key Gymnasium's and Stable-Baselines3's
wrappers read).
"""

from __future__ import annotations

import enum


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


OUTCOMES: tuple[str, ...] = tuple(o.value for o in Outcome)

# ``info["outcome"]`` of ``t6d/YCBGrasp-v0`` before its attempt has ended (not an outcome).
RUNNING = "running"
# The info key both envs report success under.
SUCCESS_INFO_KEY = "is_success"
