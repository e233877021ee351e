"""BOP19 results CSVs, read and written in this one place (bop_toolkit:bop_toolkit_lib/inout.py
``load_bop_results`` / ``save_bop_results``, version 'bop19'):

    scene_id,im_id,obj_id,score,R,t,time

one row per estimated pose; ``R`` row-major as 9 space-separated numbers, ``t`` 3 numbers in
[mm], ``time`` the wall time [s] to estimate the image's poses (the same on each of its rows),
-1 when unknown. In memory ``t`` is in metres (``sim.units``, converted here on both sides).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.pose import Pose
from sim.units import m_to_mm, mm_to_m

BOP19_HEADER = "scene_id,im_id,obj_id,score,R,t,time"


@dataclass(frozen=True)
class Bop19Row:
    """One row of a results CSV: ``line`` its line number (1-based), ``T_cam_obj`` [m]."""

    line: int
    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_cam_obj: Pose
    time: float


def read_bop19_results(path: str | Path) -> tuple[list[Bop19Row], list[str]]:
    """The rows of the results CSV at ``path`` that parse, and one problem per line that does
    not (``"line N: why"``: not 7 comma-separated fields, a number that does not parse, not 9
    numbers in R or 3 in t). A first line that is the header is skipped; so are empty lines.
    Checking what the numbers mean (finite, a rotation) is the caller's."""
    rows, problems = [], []
    for line_no, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if not line.strip() or (line_no == 1 and line.replace(" ", "").startswith(BOP19_HEADER)):
            continue
        elems = line.split(",")
        if len(elems) != 7:
            problems.append(f"line {line_no}: {len(elems)} comma-separated fields, expected 7 ({BOP19_HEADER})")
            continue
        try:
            scene_id, im_id, obj_id = int(elems[0]), int(elems[1]), int(elems[2])
            score, time = float(elems[3]), float(elems[6])
            R = np.array([float(x) for x in elems[4].split()], dtype=np.float64)
            t_mm = np.array([float(x) for x in elems[5].split()], dtype=np.float64)
        except ValueError as e:
            problems.append(f"line {line_no}: {e}")
            continue
        if R.size != 9 or t_mm.size != 3:
            problems.append(f"line {line_no}: {R.size} numbers in R and {t_mm.size} in t, expected 9 and 3")
            continue
        rows.append(Bop19Row(line_no, scene_id, im_id, obj_id, score, Pose(R.reshape(3, 3), mm_to_m(t_mm)), time))
    return rows, problems


def _num(x: float) -> str:
    return repr(float(x))  # Shortest text that parses back to the same float.


def write_bop19_results(path: str | Path, rows: Iterable) -> None:
    """Write ``rows`` (anything with ``scene_id``, ``im_id``, ``obj_id``, ``score``, ``T_cam_obj``
    [m] and ``time`` [s]; a NaN or negative time is written as -1, unknown) as a results CSV
    bop_toolkit can score."""
    lines = [BOP19_HEADER]
    for row in rows:
        R = " ".join(_num(x) for x in row.T_cam_obj.R.reshape(-1))  # row-major [9]
        t = " ".join(_num(x) for x in m_to_mm(row.T_cam_obj.t))
        time = "-1" if not row.time >= 0 else _num(row.time)  # NaN and negatives: unknown.
        lines.append(f"{int(row.scene_id)},{int(row.im_id)},{int(row.obj_id)},{_num(row.score)},{R},{t},{time}")
    Path(path).write_text("\n".join(lines) + "\n")
