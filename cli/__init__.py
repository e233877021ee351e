"""The ``t6d`` command line: one entry point (:mod:`cli.main`), one module per verb (``info``,
``generate``, ``train``, ``eval``, ``bench`` with ``bench export``, ``serve``, ``doctor``, ``viz``), and the
argument types they share (:mod:`cli.args`).

Each verb module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and keeps its heavy
imports (torch, MuJoCo) inside ``run``, so ``t6d --help`` stays fast. The top layer: it may
import every package; none imports it.
"""
