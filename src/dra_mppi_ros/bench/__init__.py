"""Benchmarks and accuracy reports (apps, not library): each module is the body of a ``scripts/`` executable.

- :mod:`.planner` (``scripts/benchmark_planner``): one full planning step per configuration;
- :mod:`.risk` (``scripts/benchmark_risk``) and :mod:`.risk_accuracy` (``scripts/risk_accuracy``): the
  collision-probability estimators alone, their cost and their error against ``exact``;
- :mod:`.perception` (``scripts/benchmark_perception``): tracker update and prediction;
- :mod:`.simulation` (``scripts/benchmark_simulation``): headless closed-loop runs;
- :mod:`.scoring` (``scripts/benchmark_scoring``): the offline scorer on synthetic bags.

No library package imports this one.
"""
