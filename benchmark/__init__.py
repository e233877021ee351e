"""The pose-to-task benchmark (``t6d bench``): every pose scored by ADD / ADD-S / AUC and by
whether the grasp it drove lifted the object.

Modules, in the order an episode passes through them:

- ``grid``: what to run -- :class:`~benchmark.grid.EstimatorSpec` x objects x seeds as
  :class:`~benchmark.grid.EpisodeSpec`, each with the key records are resumed by;
- ``worker``: one episode in a worker process (its env, estimators and library kept across
  episodes) -> its record;
- ``record``: :class:`~benchmark.record.EpisodeRecord`, the one place an episode becomes a record;
- ``runner``: the episodes of a grid run on the local pool or Ray, streamed to ``records.jsonl``;
- ``run``: :func:`~benchmark.run.run_benchmark`, a grid run into a folder and its report;
- ``report``: ``summary.json``, ``report.md`` and the plots;
- ``stats``: Wilson intervals, success in bins, bootstrap multiplicities (report and study);
- ``export``: the grid's episodes as a BOP split, for estimators elsewhere;
- ``training_scenes``: the benchmark's own scenes as training data (``t6d generate --mode bench``);
- ``tolerance_study``: the tolerance study's preset grid and its rounds (``--study tolerance``);
- ``study/``: the study's analyses (tolerance, logistic fit, rank correlation), its report
  sections and plots.

May import: ``envs``, ``t6d``, ``sim``; never ``cli``. ``t6d`` reaches it only as estimators
(``t6d.estimators``).
"""
