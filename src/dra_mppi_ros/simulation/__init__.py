"""Social-force crowd simulation, the paper's corridor scenarios and headless closed-loop runs.

Modules (imported explicitly; this package imports nothing). The scenario type (the ``/scenario``
contract) is :class:`dra_mppi_ros.task.Scenario`; only the simulator node and the apps import
this package (and the apps: experiments/, bench/).

- :mod:`.checks`: ``load_scenario`` and ``check_crowd``, the simulator's checks of a scenario's crowd
  sections (spawn layout and capacity, social-force overrides);
- :mod:`.social_force`: pedsim's force terms, vectorised, and ``SIMULATOR_SCHEMA`` (``config/simulator.yaml``);
- :mod:`.corridor`, :mod:`.spawn`: the corridor and where pedestrians enter it (``SPAWN_SCHEMA``);
- :mod:`.crowd`: :class:`~.crowd.Crowd`, the paper's unimodal (social force) and multimodal (Markov chain)
  pedestrians with the paper's noise;
- :mod:`.perception`: simulated detector, tracker + predictor pipeline;
- :mod:`.closed_loop`: :func:`~.closed_loop.run_episode` -> :class:`~.closed_loop.EpisodeOutcome`, one run
  recorded as a bag;
- the ``run_experiments`` CLI is :mod:`dra_mppi_ros.experiments.runner`
  (``benchmark_simulation``: :mod:`dra_mppi_ros.bench.simulation`).
"""

from __future__ import annotations
