"""Replay a BOP19 results CSV as an estimator: ``t6d bench --estimator bop:results.csv``.

The CSV is the format bop_toolkit writes (``scene_id,im_id,obj_id,score,R,t,time``; R
row-major, 9 numbers; t 3 numbers in [mm]; time [s], -1 unknown), for the images of
``t6d bench export`` (``scene_id = obj_id``, ``im_id = seed``). Per image the estimator returns
every row of it as a :class:`t6d.detection.Detection` (t in [m]), best score first; the harness
then picks the target's highest-scoring one (``select_target_detection``); an image without
rows gives no detection (outcome ``no_detection``). ``reported_time`` is the image's time
column [s] (None when -1).

Rows that cannot be poses -- too few fields, numbers that do not parse, non-finite values, a
rotation that is not one (``t6d.detection.pose_problem``) -- raise one
:class:`t6d.errors.BopResultsError` naming their line numbers; nothing is dropped silently.
:meth:`BopReplayEstimator.rows_outside` names the rows of images a grid does not contain.

A replay is open loop: one frame per episode, the same poses at every call. Closed loop (the
estimate re-read during the approach) needs a live estimator: a plug-in, or ``t6d serve``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

from sim.bop_results import read_bop19_results
from t6d.detection import Detection, pose_problem
from t6d.errors import BopResultsError
from t6d.estimators.base import Estimator

_SHOWN = 5  # line numbers quoted per kind of problem


def read_results_rows(path: str | Path) -> tuple[dict[tuple[int, int], list[tuple[int, Detection, float]]], list[str]]:
    """(scene_id, im_id) -> [(line number, Detection, time [s])], and the problems found (one
    string per bad line, 'line N: why'): those of :func:`sim.bop_results.read_bop19_results`,
    and rows whose score or time is not finite or whose pose is unusable
    (``t6d.detection.pose_problem``)."""
    rows: dict[tuple[int, int], list[tuple[int, Detection, float]]] = defaultdict(list)
    parsed, problems = read_bop19_results(path)
    for row in parsed:
        if not (math.isfinite(row.score) and math.isfinite(row.time)):
            problems.append(f"line {row.line}: non-finite score or time")
            continue
        problem = pose_problem(row.T_cam_obj)
        if problem is not None:
            problems.append(f"line {row.line}: {problem}")
            continue
        rows[(row.scene_id, row.im_id)].append((row.line, Detection(row.obj_id, row.score, row.T_cam_obj), row.time))
    problems.sort(key=lambda p: int(p.split(":")[0].split()[1]))  # in line order
    return dict(rows), problems


class BopReplayEstimator(Estimator):
    """The poses of a BOP19 results CSV, looked up by the image's BOP ids (:meth:`set_frame_id`).

    Args:
        path: the results CSV.
    Raises:
        BopResultsError: the file has unusable rows (their line numbers in the message).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise BopResultsError(f"no BOP results file {self.path}")
        self._rows, problems = read_results_rows(self.path)
        if problems:
            more = f" (and {len(problems) - _SHOWN} more)" if len(problems) > _SHOWN else ""
            raise BopResultsError(f"{self.path}: {len(problems)} unusable rows: " + "; ".join(problems[:_SHOWN]) + more)
        self._frame: tuple[int, int] | None = None
        self.reported_time: float | None = None

    @property
    def frames(self) -> set[tuple[int, int]]:
        """The (scene_id, im_id) pairs the file has rows for."""
        return set(self._rows)

    def rows_outside(self, frames) -> list[int]:
        """Line numbers of the rows whose image is not in ``frames`` ((scene_id, im_id) pairs)."""
        frames = set(frames)
        return sorted(n for key, rows in self._rows.items() if key not in frames for n, _, _ in rows)

    def set_frame_id(self, scene_id: int, im_id: int) -> None:
        self._frame = (int(scene_id), int(im_id))

    def estimate(self, rgb, depth, K) -> list[Detection]:
        if self._frame is None:
            raise RuntimeError(f"{type(self).__name__}({self.path}): call set_frame_id(scene_id, im_id) "
                               "before estimate() (the benchmark does, with scene_id = obj_id, im_id = seed)")
        rows = self._rows.get(self._frame, [])
        times = [t for _, _, t in rows if t >= 0]
        self.reported_time = max(times) if times else None  # BOP: one time per image, on each of its rows
        return [d for _, d, _ in sorted(rows, key=lambda r: -r[1].score)]
