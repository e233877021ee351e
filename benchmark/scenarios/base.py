"""The parts a benchmark episode is made of, each a type that owns its rules.

- a **scene kind** (:class:`SceneKind`): what is on the table and which object is the target --
  it says which worlds build it (``envs.world_config.WorldConfig``'s scene options, the collision scene
  among them), how the env is reset for an episode, which BOP ids the estimator is told, which
  objects its grid covers, and which record fields it fills;
- a **task** (:class:`Task`): what the robot does with the target -- how an episode's reset and
  record change, how its episodes run (one attempt each, or attempts in sequences);
- a **loop** (:class:`Loop`): how the attempt uses its estimator (``envs.closed_loop.LoopConfig``);
- the target's **motion** (``benchmark.scenarios.motion.Motion``, ``envs.motion.TargetMotion``).

Every part is a frozen dataclass of its own options, with units in its docstring. It declares its
command-line options (:class:`Option`, collected by ``benchmark.scenarios.registry`` for ``t6d
bench``), builds itself from their values (:meth:`Part.from_options`, refusing a bad one in one
line), gives its fragment of the episode key and its record fields, and checks the combination it
is in (:meth:`Part.problem`): each rule lives in the one part it belongs to, and a combination is
checked once, when a :class:`Scenario` or an episode is made.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any, Callable, ClassVar

if TYPE_CHECKING:
    from envs.attempt_result import AttemptResult, SceneFacts


class ScenarioError(ValueError):
    """A part's option or a combination of parts that cannot run (one line, naming the words a
    user chooses with: ``--task clear``, ``--scene clutter``)."""


@dataclass(frozen=True)
class Option:
    """A command-line option a part declares: ``flag`` (``--clutter-objects``), the parser's
    ``type`` (a ``sim.values`` parser, or any text -> value callable raising
    ``argparse.ArgumentTypeError``), ``choices``, ``metavar`` and ``help``. On the command line its
    default is None, so "not given" is told from "given at the default value"; the part's own
    default is its dataclass field's. ``field``: the part's field it sets (default: the flag's
    words joined by ``_``)."""

    flag: str
    help: str
    type: Callable[[str], Any] | None = None
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    field: str = ""

    @property
    def dest(self) -> str:
        """The attribute ``argparse`` stores the value in."""
        return self.flag.lstrip("-").replace("-", "_")

    @property
    def field_name(self) -> str:
        return self.field or self.dest


class Part:
    """What every part has: the word that chooses it among its kind (``name``, e.g. ``clutter`` for
    ``--scene clutter``), a one-line ``summary`` for the chooser's help, its :class:`Option` s."""

    kind: ClassVar[str]  # which chooser: "scene", "task", "loop", "motion"
    name: ClassVar[str]
    summary: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()

    @classmethod
    def from_options(cls, values: dict[str, Any]) -> Part:
        """The part from the values of its options that were given (field name -> value)."""
        return cls(**values)

    def key_fragment(self) -> str:
        """Its part of the episode key ("" when it adds nothing: the key of an episode stays the same
        when a part is added whose default changes nothing)."""
        return ""

    def record_fields(self) -> dict[str, Any]:
        """The record fields (``benchmark.record``) this part sets before the attempt runs."""
        return {}

    def problem(self, scenario: Scenario) -> str | None:
        """What is wrong with this part in ``scenario`` (one line), or None."""
        return None

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, **asdict(self)}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class SceneKind(Part):
    """What is on the table: one object at rest, or a pile. ``many_objects``: the target has
    neighbours (a pile), so the grasp is planned among them and the scene can be cleared."""

    kind: ClassVar[str] = "scene"
    many_objects: ClassVar[bool] = False

    def for_objects(self, obj_ids: list[int]) -> list[SceneKind]:
        """The scenes of a grid over the objects ``obj_ids`` (BOP ids): one per object, or one
        pile drawn from them all."""
        raise NotImplementedError

    def incomplete(self) -> str | None:
        """What a template lacks to be an episode's scene (its object, its pool), or None."""
        raise NotImplementedError

    def objects(self) -> tuple[int, ...]:
        """The BOP ids an episode of this scene may have as its target."""
        raise NotImplementedError

    def world_options(self) -> dict[str, Any]:
        """The ``envs.world_config.WorldConfig`` fields a world that builds this scene has."""
        raise NotImplementedError

    def env_key(self) -> tuple:
        """What of this scene the world depends on (episodes with the same key share a task env)."""
        return (self.name,)

    def reset_args(self, seed: int) -> dict[str, Any]:
        """The task env's ``reset`` keywords of an episode of ``seed``."""
        raise NotImplementedError

    def frame_id(self, seed: int) -> tuple[int, int]:
        """``(scene_id, im_id)`` the estimator is told (``Estimator.set_frame_id``)."""
        raise NotImplementedError

    def key_head(self, task: Task) -> str:
        """The scene's words in the key, between the estimator and the seed (``4``, ``clutter4-8:1-21``)."""
        raise NotImplementedError

    def identity_fields(self, seed: int) -> dict[str, Any]:
        """The record's scene fields known before the attempt."""
        return {"scene": self.name}

    def outcome_fields(self, scene: SceneFacts, result: AttemptResult | None) -> dict[str, Any]:
        """The record fields of this scene kind from the scene's facts at rest and, after an attempt
        (None: the estimator raised), what the attempt measured (``envs.attempt_result``)."""
        return {}

    def describe_grid(self, n_estimators: int, obj_ids: list[int], n_seeds: int, task: Task) -> str:
        """The grid in words, for the line ``t6d bench`` prints before it runs."""
        raise NotImplementedError


class Task(Part):
    """What the robot does with the target. ``single_attempt``: every episode is one attempt (the
    tolerance study and ``t6d bench export`` need that); ``key_word``: a word that replaces the
    scene kind's in the key (clearing's ``clear``), None to keep it."""

    kind: ClassVar[str] = "task"
    single_attempt: ClassVar[bool] = True
    key_word: ClassVar[str | None] = None

    def world_options(self) -> dict[str, Any]:
        """The ``envs.world_config.WorldConfig`` fields this task needs of the world (none for a pick)."""
        return {}

    def env_key(self) -> tuple:
        """What of this task the world depends on (with the scene's ``env_key``)."""
        return ()

    def reset_args(self, args: dict[str, Any]) -> dict[str, Any]:
        """The scene's reset keywords as this task changes them (an attempt of a clearing run starts
        from the pile the previous one left)."""
        return args

    def finish(self, record, spec, world):
        """The episode's record (``benchmark.record.EpisodeRecord``) once its attempt ran, from
        ``world`` (``envs.world.GraspWorld``) right after it."""
        return record

    def first(self) -> Task:
        """The first episode's task of the sequence this one is in (itself for one attempt)."""
        return self

    def variants(self) -> list[Task]:
        """The tasks a grid runs for this one (a sweep of its own option: several; else itself)."""
        return [self]

    @classmethod
    def run(cls, specs: list, out, episode_fn, **grid_kwargs) -> list[dict]:
        """Run (or resume) this task's episodes ``specs`` into ``out`` -> their records."""
        from benchmark.runner import run_grid

        return run_grid(specs, out, episode_fn, **grid_kwargs)


GRASP_POLICY_OPTION = Option("--grasp-policy", choices=("replan", "fixed"),
                             help="pick, place: replan (default) executes the best grasp feasible at the estimated "
                                  "pose; fixed the one grasp planned from the true pose (a grasp database's, the same "
                                  "for every estimator) placed at the estimated pose -- infeasible there: the outcome "
                                  "grasp_infeasible")


@dataclass(frozen=True)
class GraspingTask(Task):
    """A task of one grasp per episode whose grasp follows ``grasp_policy`` (``--grasp-policy``,
    ``envs.world_config.TaskConfig``): part of the key when it is not the default."""

    options: ClassVar[tuple[Option, ...]] = (GRASP_POLICY_OPTION,)

    grasp_policy: str = "replan"

    def grasp_key(self) -> str:
        return "" if self.grasp_policy == "replan" else f"|grasp={self.grasp_policy}"

    def task_config(self, **more):
        """The world's ``envs.world_config.TaskConfig`` of this task (``more``: its other fields)."""
        from envs.world_config import TaskConfig

        return TaskConfig(grasp_policy=self.grasp_policy, **more)

    def record_fields(self) -> dict[str, Any]:
        return {"task": self.name, "attempt": None, "grasp_policy": self.grasp_policy}

    def still_single_object(self, scenario: Scenario) -> str | None:
        """The rule of a task that puts the target somewhere (place, insert): one still object, whose
        goal is drawn on a free table."""
        if scenario.scene.many_objects:
            return f"task {self.name} is for scene single (a pile has no free place for the goal yet)"
        if scenario.motion.moves:
            return f"task {self.name} puts down a still target: it takes no --motion"
        return None


class Loop(Part):
    """How an attempt uses its estimator. ``closed``: estimates during the reach (its latency
    matters)."""

    kind: ClassVar[str] = "loop"
    closed: ClassVar[bool] = False

    def loop_config(self, latency_s: float):
        """The ``envs.closed_loop.LoopConfig`` of this loop with the estimator's ``latency_s`` [s]."""
        raise NotImplementedError


@dataclass(frozen=True)
class Scenario:
    """The parts of an episode but its estimator and seed; made, it has been checked."""

    scene: SceneKind
    task: Task
    loop: Loop
    motion: Part  # benchmark.scenarios.motion.Motion

    def __post_init__(self) -> None:
        problem = combination_problem(self)
        if problem:
            raise ScenarioError(problem)

    @property
    def parts(self) -> tuple[Part, ...]:
        return (self.scene, self.task, self.loop, self.motion)

    @property
    def uses_latency(self) -> bool:
        return uses_latency(self.loop, self.motion)

    @property
    def still_single_frame(self) -> bool:
        """One object at rest, estimated once: what a replayed results file or an exported split holds."""
        return not (self.scene.many_objects or self.loop.closed or self.motion.moves)


def uses_latency(loop: Loop, motion: Part) -> bool:
    """Whether the estimator's latency matters: a closed loop, or a target that moves while the
    hand waits for the first estimate."""
    return loop.closed or motion.moves


def combination_problem(scenario: Scenario) -> str | None:
    """The first part's objection to ``scenario``, or None."""
    for part in scenario.parts:
        problem = part.problem(scenario)
        if problem:
            return problem
    return None
