"""A pose a direct-regression network predicts, re-expressed for the camera that took the image.

T6D-Direct regresses ``t_cam_obj`` in metres and ``R_cam_obj`` straight from the pixels, so it
learns the intrinsics of its training images (``T6DConfig.camera_K``): shown an image of another
camera of the same size (the wrist camera's, a crop's virtual camera), it answers as if that
camera had its training intrinsics ``K_net``. The pixels it sees fix what it means:

- the object's projected centre (u, v) = ``K_net`` applied to the predicted t: the same pixel in
  the real image, so the true t lies on the real camera's ray through (u, v);
- its apparent size, which gives depth through the focal length: z = z_pred * f_image / f_net
  (f the geometric mean of fx and fy);
- its appearance, which fixes the rotation *relative to the viewing ray* (the allocentric
  rotation; Kundu et al. 2018): R = R_ray(t) R_ray(t_pred)^T R_pred (``t6d.rotation.ray_rotation``).

With ``K_image == K_net`` the pose is returned unchanged. The two cameras are compared as the
network sees them, at one image size: :func:`transfer_to_frame` scales both to the network's
input first (a frame of another size than the training images). Frames: OpenCV camera frame,
metres; pixel centres at integer coordinates.
This is the virtual-camera transfer CosyPose and GDR-Net use for crops, applied to whole images.
"""

from __future__ import annotations

import numpy as np

from sim.pose import Pose


def transfer_pose(T_pred: Pose, K_net: np.ndarray, K_image: np.ndarray) -> Pose:
    """``T_pred`` (predicted as if by a camera ``K_net``) -> the pose in the camera ``K_image``
    (both (3, 3) [px], for images of the same size)."""
    import torch

    from t6d.rotation import ray_rotation

    K_net, K_image = np.asarray(K_net, dtype=np.float64), np.asarray(K_image, dtype=np.float64)
    if np.allclose(K_net, K_image, rtol=0.0, atol=1e-9):
        return T_pred
    t = np.asarray(T_pred.t, dtype=np.float64)
    if not (np.all(np.isfinite(t)) and t[2] > 0):
        return T_pred  # behind the camera or not finite: nothing to map (t6d.detection rejects it)
    uv1 = K_net @ (t / t[2])
    z = t[2] * np.sqrt((K_image[0, 0] * K_image[1, 1]) / (K_net[0, 0] * K_net[1, 1]))
    t_new = z * np.linalg.solve(K_image, uv1)
    rays = ray_rotation(torch.from_numpy(np.stack([t_new, t])))
    R = rays[0].numpy() @ rays[1].numpy().T @ np.asarray(T_pred.R, dtype=np.float64)
    return Pose(R, t_new)


def scaled_intrinsics(K: np.ndarray, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """``K`` (3, 3) of an image of ``from_size`` (H, W) resized to ``to_size``: the resize the
    network's ``predict`` does (pixel centres at integers: u' = (u + 0.5) sx - 0.5)."""
    sy, sx = to_size[0] / from_size[0], to_size[1] / from_size[1]
    A = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    return A @ np.asarray(K, dtype=np.float64)


def transfer_to_frame(T_pred: Pose, K_net: np.ndarray, net_size: tuple[int, int], K_frame: np.ndarray,
                      frame_size: tuple[int, int], input_size: tuple[int, ...] = ()) -> Pose:
    """A network's pose for a frame of ``frame_size`` (H, W) and intrinsics ``K_frame``, the
    network having learned ``K_net`` on images of ``net_size``: with an ``input_size`` (the
    network resizes every image to it) both cameras are compared there; without one, as given."""
    if input_size:
        K_net = scaled_intrinsics(K_net, net_size, input_size)
        K_frame = scaled_intrinsics(K_frame, frame_size, input_size)
    return transfer_pose(T_pred, K_net, K_frame)
