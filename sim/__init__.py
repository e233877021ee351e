"""Simulated YCB scenes: object library, MuJoCo scene building, rendering with ground truth,
and BOP-format synthetic data.

Conventions: metres and radians inside; millimetres only in BOP files. World frame z up.
Camera frame is OpenCV's (x right, y down, z forward); MuJoCo cameras look along -z with y up,
and the conversion lives in one function. Quaternions are MuJoCo's (w, x, y, z).

This package depends on no torch. Importing it imports nothing heavy. The lowest layer: it may
import no other package of the project (``t6d``, ``envs``, ``benchmark``, ``cli`` build on it).
"""
