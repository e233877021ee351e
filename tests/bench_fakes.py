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
