"""Scene options set in ``sim.scene.SceneConfig`` reach the compiled model whatever robot and
gripper are mounted (the grippers and the Panda used to overwrite ``impratio`` with 10)."""

import dataclasses

import numpy as np
import pytest

from envs.world import GraspWorld
from sim.scene import SceneConfig


@pytest.mark.parametrize("robot,gripper", [("2f85", "builtin"), ("2f85", "menagerie"), ("panda", "builtin"),
                                           ("panda", "menagerie")])
@pytest.mark.parametrize("impratio", [1.0, 3.5])
def test_a_changed_impratio_reaches_the_compiled_model(standin_library, fast_world, robot, gripper, impratio,
                                                      request):
    if robot == "panda" or gripper == "menagerie":
        request.getfixturevalue("menagerie")  # skips without MuJoCo Menagerie
    scene = dataclasses.replace(fast_world.scene, impratio=impratio)
    config = dataclasses.replace(fast_world, scene=scene, robot=robot, gripper=gripper)
    world = GraspWorld(standin_library, config)
    try:
        built = world.build(np.random.default_rng(0), 4)
        assert built.model.opt.impratio == impratio
    finally:
        world.close_scene()


def test_the_default_impratio_is_menageries_10():
    assert SceneConfig().impratio == 10.0
