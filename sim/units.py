"""Unit conversions, in this one place: the project works in metres and radians inside;
millimetres appear at its boundaries only (BOP files, records and reports meant for people, noise
levels given on the command line) and are converted with these two functions."""

from __future__ import annotations

import numpy as np

_MM_PER_M = 1000.0


def m_to_mm(x):
    """Convert [m] to [mm] (float64 array, or 0-d array for a scalar)."""
    return np.asarray(x, dtype=np.float64) * _MM_PER_M


def mm_to_m(x):
    """Convert [mm] to [m] (float64 array, or 0-d array for a scalar)."""
    return np.asarray(x, dtype=np.float64) / _MM_PER_M
