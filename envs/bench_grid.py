"""The pose-to-task benchmark's grid: estimators x objects x seeds, one episode each.

An episode is identified by its ``EpisodeSpec.key``; its record is a pure function of the
spec (the env and the estimator are seeded from it), so records do not depend on which
worker, backend or run produced them -- except the timings, ``TIMING_FIELDS``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

# The default noise sweep: translation sigma [mm] and rotation sigma [deg], each alone and combined.
DEFAULT_NOISE_LEVELS: tuple[tuple[float, float], ...] = (
    (5.0, 0.0), (10.0, 0.0), (20.0, 0.0), (40.0, 0.0),
    (0.0, 5.0), (0.0, 10.0), (0.0, 20.0), (0.0, 40.0),
    (5.0, 5.0), (10.0, 10.0), (20.0, 20.0),
)
# Record fields that are measurements of this run, not functions of the episode: wall time of the
# attempt and of the estimator's calls [s].
TIMING_FIELDS = ("wall_time", "estimate_time")
# Benchmark episode seeds lie in [0, BENCH_SEED_LIMIT); training data uses seeds above it
# (``envs.bench_data``), so no benchmark episode is ever a training image.
BENCH_SEED_LIMIT = 2**31
# What the main job runs on its defaults: the oracle and a few levels (finishes in minutes).
QUICK_NOISE_LEVELS: tuple[tuple[float, float], ...] = ((10.0, 0.0), (0.0, 10.0), (20.0, 20.0))


REFINERS = ("", "depth", "depth_box")  # EstimatorSpec.refine: none, t6d.refine_depth pose / box-only mode


@dataclass(frozen=True)
class EstimatorSpec:
    """kind: ``oracle`` (ground truth), ``noisy`` (ground truth + Gaussian noise: translation
    sigma [mm] per axis, rotation sigma [deg] of the rotation-vector components) or ``t6d``
    (T6D-Direct from ``checkpoint``, keeping detections whose class probability is at least
    ``score_threshold``). ``refine``: ``"depth"`` wraps it in ``t6d.refine_depth.DepthRefiner``
    (name ``X+depth``), ``"depth_box"`` in its box-only ablation (``X+depth_box``: the refiner
    uses the detection's box and class, not its pose)."""

    kind: str
    trans_sigma_mm: float = 0.0
    rot_sigma_deg: float = 0.0
    checkpoint: str = ""
    score_threshold: float = 0.5
    refine: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("oracle", "noisy", "t6d"):
            raise ValueError(f"estimator kind must be oracle, noisy or t6d, found {self.kind!r}")
        if self.kind == "t6d" and not self.checkpoint:
            raise ValueError("the t6d estimator needs a checkpoint path")
        if min(self.trans_sigma_mm, self.rot_sigma_deg) < 0:
            raise ValueError(f"noise sigmas must be >= 0, found {self.trans_sigma_mm} mm, {self.rot_sigma_deg} deg")
        if self.refine not in REFINERS:
            raise ValueError(f"refine must be one of {REFINERS}, found {self.refine!r}")

    @property
    def base_label(self) -> str:
        """The label of the unrefined estimator."""
        if self.kind == "noisy":
            return f"noise t{self.trans_sigma_mm:g}mm r{self.rot_sigma_deg:g}deg"
        if self.kind == "t6d" and self.score_threshold != 0.5:
            return f"t6d score>={self.score_threshold:g}"
        return self.kind

    @property
    def label(self) -> str:
        return self.base_label + (f"+{self.refine}" if self.refine else "")

    @property
    def name(self) -> str:
        """The ``t6d.estimators.make_estimator`` name (``t6d+depth`` ...)."""
        return self.kind + (f"+{self.refine}" if self.refine else "")


@dataclass(frozen=True)
class EpisodeSpec:
    """One grasp attempt. ``depth_noise``: the label of the depth-sensor noise on the episode's
    depth images (``sim.depth_noise``; ``"off"`` for exact depth); part of the key unless off."""

    estimator: EstimatorSpec
    obj_id: int
    seed: int
    depth_noise: str = "off"

    @property
    def key(self) -> str:
        key = f"{self.estimator.label}|{self.obj_id}|{self.seed}"
        return key if self.depth_noise == "off" else f"{key}|depth={self.depth_noise}"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeSpec:
        return cls(EstimatorSpec(**d["estimator"]), int(d["obj_id"]), int(d["seed"]), d.get("depth_noise", "off"))


def estimator_specs(noise_levels=QUICK_NOISE_LEVELS, checkpoint: str = "", oracle: bool = True,
                    score_threshold: float = 0.5, names: tuple[str, ...] | None = None) -> list[EstimatorSpec]:
    """The benchmark's estimators, the oracle first (it is what the others are read against).

    ``names`` (``t6d bench --estimator``): ``oracle``, ``noisy`` (one per noise level), ``t6d``
    (needs ``checkpoint``), each optionally ``+depth`` / ``+depth_box`` (``EstimatorSpec.refine``).
    None: the oracle, every noise level, and ``t6d`` when a checkpoint is given.
    """
    if names is None:
        names = ("noisy",) + (("t6d",) if checkpoint else ())
    specs = [EstimatorSpec("oracle")] if oracle else []
    for name in names:
        kind, _, refine = name.partition("+")
        if kind == "noisy":
            cands = [EstimatorSpec("noisy", t, r) for t, r in noise_levels]
        elif kind == "t6d":
            cands = [EstimatorSpec("t6d", checkpoint=checkpoint, score_threshold=score_threshold)]
        else:
            cands = [EstimatorSpec(kind)]
        specs += [replace(c, refine=refine) for c in cands if replace(c, refine=refine) not in specs]
    return specs


def build_grid(estimators: list[EstimatorSpec], obj_ids: list[int], seeds: list[int],
               depth_noise: str = "off") -> list[EpisodeSpec]:
    """Every (estimator, object, seed), seeds outermost, so a partial run has covered every
    object and estimator at its first seeds; one seed is one scene for every estimator."""
    bad = [s for s in seeds if not 0 <= s < BENCH_SEED_LIMIT]
    if bad:
        raise ValueError(f"benchmark seeds must lie in [0, {BENCH_SEED_LIMIT}) (larger ones are training data's), "
                         f"found {bad[:3]}")
    return [EpisodeSpec(e, o, s, depth_noise) for s in seeds for o in obj_ids for e in estimators]
