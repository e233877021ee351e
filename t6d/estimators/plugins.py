"""Estimators from outside the project: ``package.module:factory`` import paths and the
entry-point group :data:`ENTRY_POINT_GROUP`.

A plug-in is a callable (a class or a function) that returns a :class:`t6d.estimators.Estimator`;
its keyword arguments come from ``--estimator-arg key=value``
(:func:`t6d.estimators.parse_estimator_args`). An installed package registers one in its
``pyproject.toml``::

    [project.entry-points."t6d_grasp.estimators"]
    cosypose = "my_lab.t6d_adapter:make_cosypose"

after which ``--estimator cosypose`` works like a built-in name. Records and reports label a
plug-in by its estimator's ``name`` attribute when it has one (a string), else by the spec.
Every way loading can fail raises one :class:`t6d.errors.EstimatorPluginError` with a one-line
message.
"""

from __future__ import annotations

import importlib
import re
from importlib import metadata

from t6d.errors import EstimatorPluginError

ENTRY_POINT_GROUP = "t6d_grasp.estimators"
_SPEC = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def is_plugin_spec(spec: str) -> bool:
    """True for ``package.module:factory`` (dotted names on both sides of one colon)."""
    return bool(_SPEC.match(spec))


def registered_estimators() -> dict[str, metadata.EntryPoint]:
    """The estimators installed packages register under :data:`ENTRY_POINT_GROUP`, by name."""
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def resolve_factory(spec: str):
    """The factory named by ``spec`` (an import path or a registered name)."""
    registered = registered_estimators()
    if spec in registered:
        try:
            return registered[spec].load()
        except Exception as e:
            raise EstimatorPluginError(f"estimator plug-in {spec!r} (entry point {registered[spec].value!r}) "
                                       f"does not load: {type(e).__name__}: {e}") from e
    if not is_plugin_spec(spec):
        raise EstimatorPluginError(f"estimator plug-in {spec!r}: expected 'package.module:factory' or one of the "
                                   f"registered names {sorted(registered)}")
    module_name, _, attr_path = spec.partition(":")
    try:
        obj = importlib.import_module(module_name)
    except Exception as e:
        raise EstimatorPluginError(f"estimator plug-in {spec!r}: module {module_name!r} does not import: "
                                   f"{type(e).__name__}: {e}") from e
    for attr in attr_path.split("."):
        if not hasattr(obj, attr):
            public = sorted(a for a in dir(obj) if not a.startswith("_"))
            raise EstimatorPluginError(f"estimator plug-in {spec!r}: {getattr(obj, '__name__', obj)!r} has no "
                                       f"attribute {attr!r}; it has {public[:12]}")
        obj = getattr(obj, attr)
    if not callable(obj):
        raise EstimatorPluginError(f"estimator plug-in {spec!r}: {attr_path!r} is a {type(obj).__name__}, "
                                   "not a callable that returns an Estimator")
    return obj


def load_plugin(spec: str, **kwargs):
    """``factory(**kwargs)`` for the factory of ``spec``, checked to be an ``Estimator``."""
    from t6d.estimators.base import Estimator

    factory = resolve_factory(spec)
    try:
        estimator = factory(**kwargs)
    except Exception as e:
        raise EstimatorPluginError(f"estimator plug-in {spec!r} raised {type(e).__name__}: {e} "
                                   f"(called with {sorted(kwargs)})") from e
    if not isinstance(estimator, Estimator):
        raise EstimatorPluginError(f"estimator plug-in {spec!r} returned a {type(estimator).__name__}, expected a "
                                   "t6d.estimators.Estimator (subclass it and implement estimate(rgb, depth, K))")
    return estimator


def plugin_label(estimator, spec: str) -> str:
    """The label of a plug-in in records: its ``name`` attribute when it is a non-empty string."""
    name = getattr(estimator, "name", None)
    return name if isinstance(name, str) and name else spec
