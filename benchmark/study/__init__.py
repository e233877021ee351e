"""The tolerance study (``t6d bench --study tolerance``): per object, how large an error of each
kind a grasp tolerates, and whether a pose metric ranks estimators as grasp success does: the
analyses, pure functions of benchmark records (the grid that runs the study is
:mod:`benchmark.tolerance_study`).

- ``records``: access to the study's fields of benchmark records;
- ``tolerance``: per-object tolerance with its paired seed bootstrap;
- ``logistic``: success on the error components, a penalised logistic fit;
- ``rank``: Kendall's tau between pose metrics' and grasp success's rankings;
- ``summary``: the three analyses as one strict-JSON summary;
- ``markdown``: the report's study sections, from that summary;
- ``plots``: the study's plots, from that summary and the records.

May import: ``benchmark.stats``, ``t6d.metrics``, ``t6d.estimators`` (noise family names) and
``sim.jsonsafe``; never the rest of ``benchmark`` (which imports it) or ``cli``.
"""
