"""A plug-in estimator (``--estimator recording_estimator:make``) that keeps a copy of every
image it is given, per BOP frame id, and answers with the ground truth: an image-reading
estimator as far as the harness knows (``envs.task_env.reads_images`` is True for it)."""

from t6d.estimators import OracleEstimator

FRAMES: dict[tuple[int, int], list[tuple]] = {}  # (scene_id, im_id) -> [(rgb, depth, K)] in call order


class RecordingEstimator(OracleEstimator):
    name = "recording"

    def __init__(self) -> None:
        super().__init__()
        self.frame = (-1, -1)

    def set_frame_id(self, scene_id: int, im_id: int) -> None:
        self.frame = (int(scene_id), int(im_id))

    def estimate(self, rgb, depth, K):
        FRAMES.setdefault(self.frame, []).append((rgb.copy(), None if depth is None else depth.copy(), K.copy()))
        return super().estimate(rgb, depth, K)


def make() -> RecordingEstimator:
    return RecordingEstimator()
