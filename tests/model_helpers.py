"""Small configurations and synthetic targets shared by the network tests."""

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from t6d.models import T6DConfig
from t6d.models.matcher import Target
from t6d.object_models import ObjectModels


# TrainConfig.model of a tiny T6D-Direct (t6d.train sets the classes from the data)
TINY_MODEL = dict(backbone="resnet18", hidden_dim=64, nheads=4, enc_layers=1, dec_layers=2, dim_feedforward=128,
                  head_hidden_dim=64, num_queries=6, dropout=0.0)


def tiny_config(**overrides) -> T6DConfig:
    """A T6D-Direct small enough to train in seconds on a CPU."""
    kw = dict(backbone="resnet18", num_classes=3, num_queries=6, hidden_dim=64, nheads=4, enc_layers=1,
              dec_layers=2, dim_feedforward=128, dropout=0.0, head_hidden_dim=64)
    kw.update(overrides)
    return T6DConfig(**kw)


def cylinder_points(n_around=60, n_high=10, radius=0.04, height=0.1) -> np.ndarray:
    """Points on a cylinder about the object z axis, on a regular angular grid [m]."""
    a = np.arange(n_around) * 2 * np.pi / n_around
    z = np.linspace(-height / 2, height / 2, n_high)
    aa, zz = np.meshgrid(a, z)
    return np.stack([radius * np.cos(aa).ravel(), radius * np.sin(aa).ravel(), zz.ravel()], 1)


def object_models(num_classes=3, points_per_object=200, symmetric=(False, True, False), seed=0) -> ObjectModels:
    rng = np.random.default_rng(seed)
    pts = [rng.normal(scale=0.03, size=(points_per_object, 3)) for _ in range(num_classes)]
    return ObjectModels(list(range(1, num_classes + 1)), pts, list(symmetric)[:num_classes])


def random_target(n_objects: int, num_classes: int, seed: int) -> Target:
    rng = np.random.default_rng(seed)
    cxcy = rng.uniform(0.25, 0.75, (n_objects, 2))
    wh = rng.uniform(0.1, 0.3, (n_objects, 2))
    t = np.column_stack([rng.uniform(-0.2, 0.2, (n_objects, 2)), rng.uniform(0.6, 1.2, n_objects)])
    return Target(
        labels=torch.from_numpy(rng.choice(num_classes, n_objects)).long(),
        boxes=torch.from_numpy(np.hstack([cxcy, wh])).float(),
        rotation=torch.from_numpy(Rotation.random(n_objects, random_state=seed).as_matrix()).float().reshape(-1, 3, 3),
        translation=torch.from_numpy(t).float(),
    )


class FakeNetwork:
    """A stand-in for ``T6DDirect`` behind ``T6DEstimator``: a config with a 120 x 160 input and
    one class (BOP id 4), trained on ``zoom_crops`` (``t6d.zoom.ZoomConfig`` fields), and
    ``predict`` answering ``answer(images)`` (a list per image)."""

    def __init__(self, answer, zoom_crops: dict | None = None):
        self.config = T6DConfig(num_classes=1, obj_ids=(4,), input_size=(120, 160), backbone="resnet18",
                                zoom_crops={} if zoom_crops is None else zoom_crops)
        self.answer = answer

    def to(self, device):
        return self

    def eval(self):
        return self

    def predict(self, images, score_threshold=0.5):
        return self.answer(images)
