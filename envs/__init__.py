"""Gymnasium grasping environments, Menagerie grippers, grasp planning from an estimated pose,
and the closed-loop pose-to-task benchmark. Environments register on import:

- ``t6d/YCBGraspTask-v0`` (:class:`envs.task_env.YCBGraspTaskEnv`): one pose-driven grasp per episode.
- ``t6d/YCBGrasp-v0`` (:class:`envs.grasp_env.YCBGraspEnv`): low-level end-effector control.

One benchmark episode (what ``t6d bench`` runs through ``envs.benchmark.run_episode``)::

    import gymnasium as gym, envs
    env = gym.make("t6d/YCBGraspTask-v0", library=lib, estimator="oracle")  # or an Estimator
    obs, info = env.reset(seed=s, options={"target_obj_id": obj_id})      # rgb, depth, K, target
    _, reward, terminated, truncated, info = env.step(0)                   # one scripted grasp
    info["outcome"], info["errors"]["add"], info["T_cam_obj_used"], info["T_cam_obj_gt"]

``gymnasium.make_vec(id, num_envs)`` runs the copies in worker processes started with
``forkserver`` (``envs.vector``: a forked worker hangs in EGL once this process has rendered).

With ``estimator=None`` the action is the target's pose (``envs.task_env.action_from_detections``).
Modules: ``menagerie`` (robot folders), ``gripper`` (floating 2F-85), ``panda`` (Panda + IK),
``scene`` (grasp scenes), ``grasps`` (grasp sets, ranking), ``placement`` (stable poses),
``grasping`` (the scripted attempt, outcomes), ``world`` (what both envs share), ``video``.

Conventions: metres and radians; world z up; camera frame OpenCV (x right, y down, z forward);
poses ``T_a_b`` map frame-b points into frame a (``sim.pose.Pose``); MuJoCo quaternions (w, x, y, z).
"""

from gymnasium.envs.registration import register, registry

if "t6d/YCBGraspTask-v0" not in registry:
    register(id="t6d/YCBGraspTask-v0", entry_point="envs.task_env:YCBGraspTaskEnv",  # always terminates at step 1
             vector_entry_point="envs.vector:make_task_vector_env")
if "t6d/YCBGrasp-v0" not in registry:
    register(id="t6d/YCBGrasp-v0", entry_point="envs.grasp_env:YCBGraspEnv", max_episode_steps=300,
             vector_entry_point="envs.vector:make_grasp_vector_env")
