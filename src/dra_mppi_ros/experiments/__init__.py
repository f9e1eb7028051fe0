"""Experiment campaigns: the apps above the library (nothing in the core imports this package).

- :mod:`.campaign`: ``run_paper_experiments`` (``make experiments``): the paper's part, the stress part and the
  free runs in one pool, scoring, the one report (RESULTS.md, with the targets);
- :mod:`.score_bags`: ``scripts/score_bags``, the offline scorer's command line (tables, CSV, plots);
- :mod:`.sweep`: ``scripts/sweep``, a grid over planner-config keys scored into a CSV and a Pareto plot;

Where the tasks of a campaign run (one run, or one bag to score, per task):

- :mod:`.backends`: the backend protocol (submit tasks, iterate completions, cancel), the local process pool
  (the default) and Ray (``--backend ray``, imported only then), the one driver loop :func:`~.backends.drive`
  with its retries, and the ``--backend`` / ``--address`` / ``--shared-out`` options;
- :mod:`.scoring`: scoring bags on a backend (``score_bags --backend ray``).

The runs themselves are :class:`dra_mppi_ros.experiments.runner.RunWork`; the campaign loop that logs their
outcomes is :func:`dra_mppi_ros.experiments.runner.run_tasks`.
"""

from __future__ import annotations
