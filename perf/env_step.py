"""Low-level env throughput: ``t6d/YCBGrasp-v0`` steps/s with and without rendering the camera
images, against bare ``mujoco.mj_step`` on the very same model in the same run.

    MUJOCO_GL=egl python perf/env_step.py [--steps 200] [--rounds 5] [--object 005_tomato_soup_can]

One env step = ``control_dt / timestep`` physics substeps (25 at the defaults) plus, with
rendering, an RGB and a depth render at 640x480; the baseline runs the same number of substeps
through ``mj_step`` directly, so the ratio is the env's overhead (Python, observation, images).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _rate(env, steps: int, rng) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-0.2, 0.2, 7).astype("float32"))
    return steps / (time.perf_counter() - t0)


def main(argv=None) -> int:
    import gymnasium as gym
    import mujoco
    import numpy as np

    import envs  # noqa: F401
    from sim.objects import ObjectLibrary

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds of env / bare (medians)")
    p.add_argument("--object", default=None, help="target name (default: the library's first)")
    args = p.parse_args(argv)
    lib = ObjectLibrary.from_env()
    obj = lib.by_name(args.object) if args.object else next(iter(lib))
    rng = np.random.default_rng(0)
    env = gym.make("t6d/YCBGrasp-v0", library=lib, target_obj_ids=[obj.obj_id], image_obs=False)
    u = env.unwrapped
    env_rates, bare_rates = [], []
    for _ in range(args.rounds):  # interleaved, so a busy machine slows both alike; medians reported
        env_rates.append(_rate(env, args.steps, rng))
        # The same model from the same reset state, the same substeps per call as env.step.
        env.reset(seed=0)
        m, d, nsub = u.world.scene.model, u.world.scene.data, u.n_substeps
        t0 = time.perf_counter()
        for _ in range(args.steps):
            mujoco.mj_step(m, d, nstep=nsub)
        bare_rates.append(args.steps * nsub / (time.perf_counter() - t0))
    env.close()
    env = gym.make("t6d/YCBGrasp-v0", library=lib, target_obj_ids=[obj.obj_id], image_obs=True)
    results = {False: float(np.median(env_rates)), True: _rate(env, max(20, args.steps // 4), rng)}
    bare = float(np.median(bare_rates))
    env.close()
    print(f"object {obj.name}; {nsub} substeps of {m.opt.timestep * 1e3:g} ms per env step (control {nsub * m.opt.timestep * 1e3:g} ms)")
    print(f"bare mujoco.mj_step          : {bare:10.0f} steps/s  = {bare / nsub:8.1f} env-step equivalents/s "
          f"({bare * m.opt.timestep:.1f}x real time)")
    print(f"env step, no rendering       : {results[False]:10.1f} steps/s  ratio to bare {results[False] / (bare / nsub):.2f}")
    print(f"env step, rgb+depth 640x480  : {results[True]:10.1f} steps/s  ratio to bare {results[True] / (bare / nsub):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
