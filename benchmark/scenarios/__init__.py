"""The types a benchmark episode is composed of -- scene kind, task, loop, motion -- each owning its
options, key fragment, record fields and rules (:mod:`benchmark.scenarios.base`), and the registry
the command line reads them from (:mod:`benchmark.scenarios.registry`)."""
