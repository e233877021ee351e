"""Shared fixtures. Tests run on the CPU with few threads so that two test processes and a
renderer can share the two cores."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(autouse=True, scope="session")
def _torch_threads():
    try:
        import torch
    except ImportError:  # sim-only environments
        yield
        return
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    yield


# -- sim/: the object libraries (stand-ins always; the real YCB-Video meshes when
# T6D_MODELS_DIR is set, else the tests that need them skip).
@pytest.fixture(scope="session")
def standin_library():
    from sim.objects import ObjectLibrary

    return ObjectLibrary.standins()


@pytest.fixture(scope="session")
def ycb_library():
    path = os.environ.get("T6D_MODELS_DIR")
    if not path:
        pytest.skip("T6D_MODELS_DIR unset: no real YCB-Video meshes")
    from sim.objects import ObjectLibrary

    return ObjectLibrary.load(path)


# -- envs/: MuJoCo Menagerie. The envs run without it (the built-in gripper); the tests of
# Menagerie's own models (the Panda, the shared copy) skip when MENAGERIE_ROOT is unset.
@pytest.fixture(scope="session")
def menagerie():
    if not os.environ.get("MENAGERIE_ROOT"):
        pytest.skip("MENAGERIE_ROOT unset (a MuJoCo Menagerie model)")


# -- t6d/: a tiny BOP dataset written by sim's generator, shared by the dataset and training tests.
TINY_BOP_OBJ_IDS = (1, 3, 6)


@pytest.fixture(scope="session")
def tiny_bop_dataset(tmp_path_factory):
    """(root, split): 3 scenes x 2 images at 160x120 of stand-ins 1, 3 and 6, no shadows."""
    from sim.camera import YCBV_INTRINSICS, Intrinsics
    from sim.generate import GenerateConfig, prepare_output, write_scene
    from sim.objects import ObjectLibrary
    from sim.scene import SceneConfig

    k = YCBV_INTRINSICS
    small = Intrinsics(160, 120, k.fx / 4, k.fy / 4, k.cx / 4, k.cy / 4)
    root = tmp_path_factory.mktemp("bop")
    library = ObjectLibrary.standins().subset(TINY_BOP_OBJ_IDS)
    config = GenerateConfig(images_per_scene=2, seed=0, split="train_synt", shadows=False, intrinsics=small,
                            scene=SceneConfig(n_objects=(2, 3)))
    split_dir, _ = prepare_output(root, library, config)
    for scene_id in range(3):
        write_scene(library, split_dir, scene_id, config)
    return root, "train_synt"


# -- envs/: the one fast configuration of the env tests: small grasp sets (600 surface samples,
# 60 pairs, 8 approach directions, 1,500 cloud points instead of 3,000 / 300 / 16 / 4,000) make a
# world's per-object preparation ~5x cheaper; everything else is the benchmark's WorldConfig.
@pytest.fixture(scope="session")
def fast_grasp_set():
    from envs.grasp_sets import GraspSetConfig

    return GraspSetConfig(n_samples=600, max_pairs=60, n_approach=8, n_cloud=1500)


@pytest.fixture(scope="session")
def fast_world(fast_grasp_set):
    from envs.world_config import WorldConfig

    return WorldConfig(grasp_set=fast_grasp_set)
