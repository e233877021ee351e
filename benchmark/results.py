"""A results folder's records as a table: ``load(folder)`` -> a pandas ``DataFrame``, one row per
episode (attempt), one column per record field (``benchmark.record``: every schema this version
reads, with an older schema's declared defaults), in the record's field order; ``df.attrs["units"]``
maps a column to its unit (``"mm"``, ``"deg"``, ``"s"`` ...; "" for none). A field a record leaves
empty (no pose, not a pile) is a missing value (``NaN`` / ``None``).

pandas, not polars: a grid is 10^2-10^4 episodes, which pandas loads in under a second with every
record checked and an old schema's defaults applied (``perf/results_load.py``, 2 shared cores: 10^4
records 0.72 s, twice the plain JSON read; polars' ``read_ndjson`` 0.10 s, but without those
checks), and pandas is what the plotting and statistics libraries the field uses take as they are
(matplotlib, seaborn, statsmodels, scipy's ``stats`` on columns).

    from benchmark.results import load
    df = load("runs/bench")
    df.groupby(["estimator", "object"])["success"].mean().unstack()
"""

from __future__ import annotations

import math
import os
from typing import Any

import pandas as pd

from benchmark.record import FIELD_GROUP, UNITS, read_record
from benchmark.runner import read_records


def frame(records: list[dict[str, Any]]) -> pd.DataFrame:
    """The records (``EpisodeRecord`` dicts, of any schema this version reads) as a table."""
    rows = [read_record(r) for r in records]
    columns = list(FIELD_GROUP) + ["schema"]
    df = pd.DataFrame.from_records(rows, columns=columns) if rows else pd.DataFrame(columns=columns)
    df.attrs["units"] = {c: UNITS.get(c, "") for c in columns}
    return df


def table(records: list[dict[str, Any]]) -> pd.DataFrame:
    """The records as they are (a report's relabelled ones, with ``base_estimator``, or a folder's
    older lines without every field) as a table for group-bys: a field a record lacks is missing.
    No records: an empty table with the record's columns."""
    return pd.DataFrame.from_records(records) if records else pd.DataFrame(columns=list(FIELD_GROUP))


def missing(v) -> bool:
    """A table's missing value (None, NaN): a field the record left empty or lacked."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def column(g: pd.DataFrame, name: str, default=None) -> list:
    """A column's values, None for missing ones (and ``default`` throughout when no record has the
    field: records written before it existed)."""
    if name not in g:
        return [default] * len(g)
    return [default if missing(v) else v for v in g[name]]


def rows(g: pd.DataFrame) -> list[dict[str, Any]]:
    """A group's records as dicts again, missing values dropped (as the record lacked them)."""
    return [{k: v for k, v in r.items() if not missing(v)} for r in g.to_dict("records")]


def load(folder: str | os.PathLike) -> pd.DataFrame:
    """The records of the results folder ``folder`` (its ``records.jsonl``) as a table."""
    return frame(read_records(folder))


__all__ = ["load", "frame", "table", "rows", "column", "missing"]
