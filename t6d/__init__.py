"""T6D-Direct: DETR-based multi-object 6D pose direct regression, and everything about poses.

Conventions kept across the package:
- Units are metres and radians; millimetres and degrees appear only at file boundaries.
- Camera frame is OpenCV's: x right, y down, z forward.
- A pose ``(R, t)`` named ``*_cam_obj`` maps object-frame points into the camera frame:
  ``x_cam = R @ x_obj + t``.

Importing this package does not import torch; import ``t6d.models`` for the network.

Holds the network (``models/``), rotations, boxes, metrics, checkpoints, the dataset, training
and evaluation, and every estimator (``estimators/``). May import ``sim`` (poses, units, the
BOP formats, the object library); never ``envs``, ``benchmark`` or ``cli``.
"""

__version__ = "0.1.0"
