"""A target that moves: ``none``, ``slide:V`` (a belt carries it over the table at V m/s from the
first image on) or ``push:V`` (an impulse gives it V m/s once, at a seeded moment of the approach).

``slide`` puts a conveyor belt under the target: a 1.0 m x 0.3 m x 4 mm plate lying on the table,
its long axis along the seeded direction, on a slide joint along that axis driven by a velocity
actuator (kv = 2e4 N s/m on a 200 kg plate: a 10 ms time constant, and the loads of a grasp move
it by < 0.1 mm/s). The target rests on the plate and friction carries it, as on a real belt,
so a gripper that pushes it meets the belt's friction, and a lifted object leaves the belt. The
plate does not touch the table (an ``exclude`` pair with the world body); its top is
``BELT_THICKNESS`` above the table top, where the target is placed, and it wears the table's
material, so the images of a moving target differ from a still one's by the motion, not by the
look of a belt. The belt is still while the scene settles and starts at the first image
(``MotionDriver.start``).

``push`` gives the target's free joint a horizontal velocity of V m/s in the seeded direction at
a time drawn uniformly from the approach's straight part (``PUSH_WINDOW`` after the first image);
the table's friction then stops it (with the table's friction 1, V^2 / 2g: 1.3 cm at 0.5 m/s).

The direction (and push time) come from a generator keyed off the scene's seed (``motion_rng``),
so a seed gives the same scene, look and direction at every speed. Speeds in m/s, lengths in m, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.errors import EnvConfigError

MOTION_KINDS = ("none", "slide", "push")
BELT_BODY, BELT_JOINT, BELT_ACTUATOR = "belt", "belt_slide", "belt_drive"
BELT_HALF_SIZE = (0.5, 0.15)  # [m] along, across the direction
BELT_THICKNESS = 0.004  # [m]
BELT_MASS = 200.0  # [kg]
BELT_KV = 2.0e4  # [N s/m]
PUSH_WINDOW = (1.5, 2.5)  # [s] after the first image: the approach's straight 10 cm (GraspExecConfig)


@dataclass(frozen=True)
class TargetMotion:
    """``kind`` (:data:`MOTION_KINDS`) and ``speed`` [m/s] (0 for ``none``)."""

    kind: str = "none"
    speed: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in MOTION_KINDS:
            raise EnvConfigError(f"motion must be one of {MOTION_KINDS}, found {self.kind!r}")
        if not (np.isfinite(self.speed) and self.speed >= 0):
            raise EnvConfigError(f"the target's speed must be a finite number >= 0 m/s, found {self.speed}")
        if self.kind == "none" and self.speed:
            raise EnvConfigError("motion 'none' has no speed")

    @property
    def label(self) -> str:
        """``none``, ``slide:0.05``, ``push:0.5``: the text :meth:`parse` reads."""
        return "none" if self.kind == "none" else f"{self.kind}:{self.speed:g}"

    @property
    def moves(self) -> bool:
        return self.kind != "none" and self.speed > 0

    @property
    def on_belt(self) -> bool:
        """Whether the scene has a belt under the target (a ``slide`` that moves)."""
        return self.kind == "slide" and self.moves

    @classmethod
    def parse(cls, text: str) -> TargetMotion:
        """``none`` | ``slide:V`` | ``push:V`` (V in m/s, >= 0) -> a TargetMotion; anything else an
        ``EnvConfigError`` in one line."""
        t = str(text).strip().lower()
        if t in ("", "none"):
            return cls()
        kind, sep, value = t.partition(":")
        if kind not in MOTION_KINDS[1:] or not sep:
            raise EnvConfigError(f"motion must be none, slide:V or push:V (V in m/s), found {text!r}")
        try:
            speed = float(value)
        except ValueError:
            raise EnvConfigError(f"motion {text!r}: the speed must be a number in m/s, found {value!r}") from None
        if not (np.isfinite(speed) and speed >= 0):
            raise EnvConfigError(f"motion {text!r}: the speed must be a finite number >= 0 m/s")
        return cls(kind, speed)


@dataclass(frozen=True)
class MotionPlan:
    """What one scene's motion draws: the unit direction (x, y) in the world and, for a push,
    its time after the first image [s]."""

    direction: np.ndarray
    push_time: float


_MOTION_KEY = 0x6D6F74  # "mot"


def motion_rng(scene_rng: np.random.Generator) -> np.random.Generator:
    """The motion's own generator for a scene built from ``scene_rng``: keyed off its seed
    (``SeedSequence(entropy, spawn_key + (key,))``), neither drawing from it nor spawning a child
    of it, so the scene and its look are the same with and without motion."""
    ss = scene_rng.bit_generator.seed_seq
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, _MOTION_KEY)))


def draw_motion(rng: np.random.Generator, motion: TargetMotion) -> MotionPlan:
    """The seeded direction and push time of ``motion`` from ``rng`` (a child generator)."""
    phi = rng.uniform(0.0, 2 * np.pi)
    push_time = rng.uniform(*PUSH_WINDOW)
    return MotionPlan(np.array([np.cos(phi), np.sin(phi)]), float(push_time))


def add_belt(spec, centre_xy, direction: np.ndarray, table_top_z: float) -> None:
    """Add the belt (module docstring) to an uncompiled ``MjSpec``, centred at ``centre_xy`` [m]
    on the table top, its long axis along ``direction`` (unit (x, y))."""
    import mujoco

    yaw = float(np.arctan2(direction[1], direction[0]))
    quat = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    body = spec.worldbody.add_body(name=BELT_BODY, pos=[centre_xy[0], centre_xy[1], table_top_z + BELT_THICKNESS / 2],
                                   quat=quat)
    body.add_joint(name=BELT_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1.0, 0.0, 0.0])
    hx, hy, hz = BELT_HALF_SIZE[0], BELT_HALF_SIZE[1], BELT_THICKNESS / 2
    # explicit inertia: the scene takes masses from its collision group only (sim.scene)
    body.explicitinertial = True
    body.mass = BELT_MASS
    body.inertia = [BELT_MASS / 3 * (hy ** 2 + hz ** 2), BELT_MASS / 3 * (hx ** 2 + hz ** 2),
                    BELT_MASS / 3 * (hx ** 2 + hy ** 2)]
    # the table's own look (sim.scene's "table_mat"), so a moving target's images differ from a
    # still one's only by the motion, not by a belt a network never saw
    look = {"material": "table_mat"} if any(m.name == "table_mat" for m in spec.materials) else {"rgba": [0.5, 0.5, 0.5, 1]}
    body.add_geom(name="belt_plate", type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz],
                  friction=[1.0, 0.005, 0.0001], **look)
    spec.add_exclude(bodyname1="world", bodyname2=BELT_BODY)
    spec.add_actuator(name=BELT_ACTUATOR, target=BELT_JOINT, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                      gainprm=[BELT_KV] + [0.0] * 9, biasprm=[0.0, 0.0, -BELT_KV] + [0.0] * 7,
                      gaintype=mujoco.mjtGain.mjGAIN_FIXED, biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                      ctrlrange=[-5.0, 5.0], ctrllimited=True)


class MotionDriver:
    """Moves the target of one attempt: :meth:`start` at the first image, :meth:`tick` after every
    control step (the push's moment). ``target_body``: the target's body id."""

    def __init__(self, model, data, motion: TargetMotion, plan: MotionPlan, target_body: int) -> None:
        import mujoco

        self.m, self.d, self.motion, self.plan = model, data, motion, plan
        self._actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, BELT_ACTUATOR)
        jnt = model.body_jntadr[target_body]
        self._dof = int(model.jnt_dofadr[jnt])
        belt = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, BELT_JOINT)
        self._belt_qpos = int(model.jnt_qposadr[belt]) if belt >= 0 else -1
        self._t0 = None
        self._pushed = False

    def start(self) -> None:
        """The first image is taken now: the belt runs from here on; a push's clock starts."""
        self._t0 = float(self.d.time)
        if self.motion.kind == "slide" and self._actuator >= 0:
            self.d.ctrl[self._actuator] = self.motion.speed

    def tick(self) -> None:
        if self.motion.kind != "push" or self._pushed or self._t0 is None:
            return
        if self.d.time - self._t0 >= self.plan.push_time:
            self.d.qvel[self._dof:self._dof + 2] += self.motion.speed * self.plan.direction
            self._pushed = True

    def carried(self) -> np.ndarray:
        """(3,) how far the belt has moved since the scene was built [m] (world; 0 without a belt):
        where it alone would have carried the target."""
        if self._belt_qpos < 0:
            return np.zeros(3)
        return np.array([*(float(self.d.qpos[self._belt_qpos]) * self.plan.direction), 0.0])

