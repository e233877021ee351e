"""A stand-in episode for testing the benchmark runner without physics: its record is a pure
function of the spec (but for wall_time), as a real episode's is."""

import time

import numpy as np


def fake_episode(spec) -> dict:
    rng = np.random.default_rng([spec.seed, spec.scene.obj_id, int(spec.estimator.trans_sigma_mm), int(spec.estimator.rot_sigma_deg)])
    error = abs(rng.normal(0.0, 0.002 + spec.estimator.trans_sigma_mm / 1000))
    success = bool(error < 0.015)
    time.sleep(0.01)
    return {"key": spec.key, "estimator": spec.estimator.label, "kind": spec.estimator.kind,
            "trans_sigma_mm": spec.estimator.trans_sigma_mm, "rot_sigma_deg": spec.estimator.rot_sigma_deg,
            "obj_id": spec.scene.obj_id, "object": f"obj{spec.scene.obj_id}", "seed": spec.seed, "symmetric": False,
            "score": 1.0, "add": error, "adds": error / 2, "add_s": error, "rot_err_deg": 0.0,
            "trans_err_mm": 1000 * error, "outcome": "success" if success else "slipped", "success": success,
            "wall_time": time.perf_counter() % 1}


class Soup:
    """A target's model as a record reads it (``sim.object_model.ObjectModel``'s fields)."""

    obj_id, name, symmetric, diameter = 4, "005_tomato_soup_can", False, 0.1


def synthetic_record(spec, outcome: str, errors=None, *, obj=Soup, pile=None, score: float | None = 1.0,
                     detail: str = "", n_feasible_grasps: int = 12, sim_time: float = 5.0, estimate_time: float = 0.01,
                     wall_time: float = 0.2):
    """The record (``EpisodeRecord``) of an attempt that measured ``errors`` (``t6d.metrics.PoseErrors``;
    None: no usable pose) and ended in ``outcome``, built through the one path a real one takes
    (``EpisodeRecord.from_attempt``); ``pile``: its ``envs.attempt_result.PileFacts``."""
    from benchmark.record import EpisodeRecord
    from envs.attempt_result import AttemptResult, EstimateFacts, LoopFacts, PlanFacts, SceneFacts
    from envs.outcome import Outcome
    from t6d.metrics import PoseErrors

    errors = PoseErrors.miss(float("nan")) if errors is None else errors
    result = AttemptResult(Outcome(outcome), detail, obj.obj_id, obj.name, np.eye(4),
                           EstimateFacts(1, errors, score), SceneFacts(-1 if pile else 0, True, True, None, pile),
                           plan=PlanFacts(n_feasible_grasps), sim_time=sim_time, loop=LoopFacts(errors))
    return EpisodeRecord.from_attempt(spec, result, label=spec.estimator.label, robot="2f85", gripper="g", obj=obj(),
                                      estimate_time=estimate_time, wall_time=wall_time)

