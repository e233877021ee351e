"""The robots that grasp: MuJoCo Menagerie's folders (``menagerie``), the free-floating 2F-85
gripper or the built-in parallel jaw made to its figures (``gripper``, ``builtin_gripper``), and
the Franka Panda carrying the 2F-85 with differential IK (``panda``).

Frames: world z up; a gripper's pinch frame has x along the closing direction, z along the
approach, origin between the pads. May import ``sim`` and ``envs.errors`` only.
"""
