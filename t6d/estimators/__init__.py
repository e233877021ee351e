"""Pose estimators behind one interface: ``estimate(rgb, depth, K) -> list[Detection]``.

Modules, lowest first (each imports only those above it in this list, and the package's
``__init__`` imports the public names of all of them):

- ``base``: :class:`Estimator` (the interface) and :func:`check_inputs`;
- ``ground_truth``: the oracle, the oracle with Gaussian noise, with structured noise;
- ``network``: T6D-Direct (:class:`T6DEstimator`);
- ``refine_depth``: the depth refiner (``X+depth``, ``X+depth_box``) wrapping another estimator;
- ``bop_replay``: a replayed BOP19 results CSV (``bop:PATH``);
- ``remote``: an estimator served by ``t6d serve`` (``remote:tcp://HOST:PORT``);
- ``plugins``: estimators from outside (``package.module:factory``, entry points);
- ``names``: the estimator-name grammar and the plug-in argument grammar, parsed once;
- ``factory``: :func:`make_estimator`, the one place that imports every implementation.

Poses are ``T_cam_obj`` in the OpenCV camera frame (x right, y down, z forward), metres.
May import: ``sim`` and the rest of ``t6d``; never ``envs``, ``benchmark`` or ``cli``.
"""

from t6d.estimators.base import Estimator, FrameContext, GroundTruth, check_inputs
from t6d.estimators.factory import BUILTIN_ESTIMATORS, make_estimator
from t6d.estimators.ground_truth import (
    GRASP_AXIS_FAMILIES,
    MODEL_AXIS_FAMILIES,
    NOISE_REFERENCE_DEPTH,
    NOISE_FAMILIES,
    TRANSLATION_FAMILIES,
    NoisyOracleEstimator,
    OracleEstimator,
    StructuredNoiseEstimator,
    noise_family_unit,
    parse_noise_family,
    random_rotation_perturbation,
)
from t6d.estimators.names import (
    BUILTIN_NAMES,
    REFINE_SUFFIXES,
    SOURCE_KINDS,
    EstimatorName,
    check_known,
    parse_estimator_args,
    parse_estimator_name,
    split_refine,
)
from t6d.estimators.network import T6DEstimator

__all__ = [
    "BUILTIN_ESTIMATORS", "BUILTIN_NAMES", "GRASP_AXIS_FAMILIES", "MODEL_AXIS_FAMILIES", "NOISE_FAMILIES",
    "NOISE_REFERENCE_DEPTH", "REFINE_SUFFIXES", "SOURCE_KINDS", "TRANSLATION_FAMILIES", "Estimator", "EstimatorName",
    "FrameContext", "GroundTruth",
    "NoisyOracleEstimator", "OracleEstimator", "StructuredNoiseEstimator", "T6DEstimator", "check_inputs",
    "check_known", "make_estimator", "noise_family_unit", "parse_estimator_args", "parse_estimator_name",
    "parse_noise_family", "random_rotation_perturbation", "split_refine",
]
