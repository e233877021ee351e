"""The object models the losses need: model points and a symmetry flag per class label.

A small registry passed to the criterion (never a global): class label ``i`` (0-based, as
the network's logits) is the object with BOP id ``obj_ids[i]``; ``points[i]`` are its model
points [m] in the object frame (the paper subsamples 1,500 points from each mesh).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import torch


class ObjectModels:
    def __init__(self, obj_ids: Sequence[int], points: Sequence[np.ndarray] | np.ndarray,
                 symmetric: Sequence[bool], names: Sequence[str] | None = None):
        """obj_ids: BOP ids by class label; points: per class a (P, 3) array [m], the same P for
        all; symmetric: per class, use the symmetry-aware (ShapeMatch) loss."""
        pts = [np.asarray(p, dtype=np.float32) for p in points]
        if not (len(obj_ids) == len(pts) == len(symmetric)):
            raise ValueError(f"obj_ids ({len(obj_ids)}), points ({len(pts)}) and symmetric ({len(symmetric)}) "
                             "must have one entry per class")
        shapes = {p.shape for p in pts}
        if len(shapes) != 1 or next(iter(shapes))[1:] != (3,):
            raise ValueError(f"every class needs a (P, 3) point array with the same P, found shapes {sorted(shapes)}")
        self.obj_ids = tuple(int(i) for i in obj_ids)
        self.names = tuple(names) if names is not None else tuple(f"obj_{i:06d}" for i in self.obj_ids)
        self.points = torch.from_numpy(np.stack(pts))  # [C, P, 3] m
        self.symmetric = torch.tensor([bool(s) for s in symmetric])  # [C]

    def __len__(self) -> int:
        return len(self.obj_ids)

    def label_of(self, obj_id: int) -> int:
        try:
            return self.obj_ids.index(int(obj_id))
        except ValueError:
            raise KeyError(f"object id {obj_id} is not among the model's classes {self.obj_ids}") from None

    @classmethod
    def from_library(cls, objects: Iterable, obj_ids: Sequence[int] | None = None) -> ObjectModels:
        """From ``sim`` library objects (anything with obj_id, name, points, symmetric).

        ``obj_ids``: the class order (label ``i`` is ``obj_ids[i]``, as the model's and the dataset's
        labels); it must be given whenever that order is not ascending obj_id (the default)."""
        objects = sorted(objects, key=lambda o: o.obj_id)
        if obj_ids is not None:
            by_id = {o.obj_id: o for o in objects}
            objects = [by_id[int(i)] for i in obj_ids]
        return cls([o.obj_id for o in objects], [o.points for o in objects],
                   [o.symmetric for o in objects], [o.name for o in objects])
