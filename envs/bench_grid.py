"""The pose-to-task benchmark's grid: estimators x objects x seeds, one episode each.

An episode is identified by its ``EpisodeSpec.key``; its record is a pure function of the
spec (the env and the estimator are seeded from it), so records do not depend on which
worker, backend or run produced them -- except ``wall_time``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

# The default noise sweep: translation sigma [mm] and rotation sigma [deg], each alone and combined.
DEFAULT_NOISE_LEVELS: tuple[tuple[float, float], ...] = (
    (5.0, 0.0), (10.0, 0.0), (20.0, 0.0), (40.0, 0.0),
    (0.0, 5.0), (0.0, 10.0), (0.0, 20.0), (0.0, 40.0),
    (5.0, 5.0), (10.0, 10.0), (20.0, 20.0),
)
# Benchmark episode seeds lie in [0, BENCH_SEED_LIMIT); training data uses seeds above it
# (``envs.bench_data``), so no benchmark episode is ever a training image.
BENCH_SEED_LIMIT = 2**31
# What the main job runs on its defaults: the oracle and a few levels (finishes in minutes).
QUICK_NOISE_LEVELS: tuple[tuple[float, float], ...] = ((10.0, 0.0), (0.0, 10.0), (20.0, 20.0))


@dataclass(frozen=True)
class EstimatorSpec:
    """kind: ``oracle`` (ground truth), ``noisy`` (ground truth + Gaussian noise: translation
    sigma [mm] per axis, rotation sigma [deg] of the rotation-vector components) or ``t6d``
    (T6D-Direct from ``checkpoint``, keeping detections whose class probability is at least
    ``score_threshold``)."""

    kind: str
    trans_sigma_mm: float = 0.0
    rot_sigma_deg: float = 0.0
    checkpoint: str = ""
    score_threshold: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in ("oracle", "noisy", "t6d"):
            raise ValueError(f"estimator kind must be oracle, noisy or t6d, found {self.kind!r}")
        if self.kind == "t6d" and not self.checkpoint:
            raise ValueError("the t6d estimator needs a checkpoint path")
        if min(self.trans_sigma_mm, self.rot_sigma_deg) < 0:
            raise ValueError(f"noise sigmas must be >= 0, found {self.trans_sigma_mm} mm, {self.rot_sigma_deg} deg")

    @property
    def label(self) -> str:
        if self.kind == "noisy":
            return f"noise t{self.trans_sigma_mm:g}mm r{self.rot_sigma_deg:g}deg"
        if self.kind == "t6d" and self.score_threshold != 0.5:
            return f"t6d score>={self.score_threshold:g}"
        return self.kind


@dataclass(frozen=True)
class EpisodeSpec:
    estimator: EstimatorSpec
    obj_id: int
    seed: int

    @property
    def key(self) -> str:
        return f"{self.estimator.label}|{self.obj_id}|{self.seed}"

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeSpec:
        return cls(EstimatorSpec(**d["estimator"]), int(d["obj_id"]), int(d["seed"]))


def estimator_specs(noise_levels=QUICK_NOISE_LEVELS, checkpoint: str = "", oracle: bool = True,
                    score_threshold: float = 0.5) -> list[EstimatorSpec]:
    specs = [EstimatorSpec("oracle")] if oracle else []
    specs += [EstimatorSpec("noisy", t, r) for t, r in noise_levels]
    if checkpoint:
        specs.append(EstimatorSpec("t6d", checkpoint=checkpoint, score_threshold=score_threshold))
    return specs


def build_grid(estimators: list[EstimatorSpec], obj_ids: list[int], seeds: list[int]) -> list[EpisodeSpec]:
    """Every (estimator, object, seed), seeds outermost, so a partial run has covered every
    object and estimator at its first seeds; one seed is one scene for every estimator."""
    bad = [s for s in seeds if not 0 <= s < BENCH_SEED_LIMIT]
    if bad:
        raise ValueError(f"benchmark seeds must lie in [0, {BENCH_SEED_LIMIT}) (larger ones are training data's), "
                         f"found {bad[:3]}")
    return [EpisodeSpec(e, o, s) for s in seeds for o in obj_ids for e in estimators]
