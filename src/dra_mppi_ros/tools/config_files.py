"""The configuration files generated from their schemas: :data:`CONFIG_FILES`, one entry per file of ``config/``.

Each default file (``config/planner.yaml``, ...) is :func:`~dra_mppi_ros.configuration.render.render_yaml` of
its schema under a header saying what the file is for: the schema is the one place a default, a doc or a range
is written. ``scripts/write_configs`` rewrites the files, ``scripts/write_configs --check`` names those that
differ (a test fails on them). Files of overrides (``planner_paper.yaml``, ``scenarios/*.yaml``) are
written by hand and are not listed.

Schemas are named as ``module:ATTRIBUTE`` and imported when a file is rendered: the schemas live with the code
that uses them, one of them with an app (the campaign's ``EXPERIMENTS_SCHEMA``), which is why this registry is
set-up tooling (``tools/``, beside the script that writes the files) and not part of ``configuration/``, which
the library's core uses.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from dra_mppi_ros.configuration.files import source_config_dir
from dra_mppi_ros.configuration.render import render_yaml
from dra_mppi_ros.configuration.schema import Schema

__all__ = ["CONFIG_FILES", "ConfigFile", "config_file", "stale_files", "write_files"]

#: The header's last paragraph: where the file comes from and how to change it.
GENERATED_NOTE = (
    "Generated from %s by scripts/write_configs; do not edit it here: edit the schema (defaults, docs), "
    "then rerun scripts/write_configs (--check names the files that differ)."
)


@dataclass(frozen=True)
class ConfigFile:
    """One generated file: its name under ``config/``, its schema (``module:ATTRIBUTE``) and what it is for."""

    name: str
    schema_ref: str
    purpose: str

    def schema(self) -> Schema:
        module, _, attribute = self.schema_ref.partition(":")
        return getattr(importlib.import_module(module), attribute)

    def header(self) -> str:
        return self.purpose.strip("\n") + "\n\n" + GENERATED_NOTE % self.schema_ref.replace(":", ".")

    def render(self) -> str:
        return render_yaml(self.schema(), self.header())


CONFIG_FILES = (
    ConfigFile("planner.yaml", "dra_mppi_ros.planning.config:PLANNER_SCHEMA", """\
DRA-MPPI planner (validated by dra_mppi_ros.planning.config.PLANNER_SCHEMA; unknown keys are errors).
Paper values: K=400, T=20, dt=0.2 s, N_mc=20000, sigma=0.05, v_ref=2 m/s, eta in [5, 10].
The cost weights are this implementation's (the paper gives none): a risk violation (risk_hard per
step) outweighs any tracking/speed/rotation cost a rollout can collect; risk_soft keeps CP low even
below sigma; tracking is soft enough to leave the centreline by ~2 m to pass a pedestrian."""),
    ConfigFile("predictor.yaml", "dra_mppi_ros.prediction.config:PREDICTOR_SCHEMA", """\
Pedestrian predictor (dra_mppi_ros.prediction.make_predictor), validated by PREDICTOR_SCHEMA."""),
    ConfigFile("tracker.yaml", "dra_mppi_ros.tracking.config:TRACKER_SCHEMA", """\
Pedestrian tracker (dra_mppi_ros.tracking.MultiTargetTracker), validated by TRACKER_SCHEMA.
One constant-velocity Kalman filter per pedestrian, state [x, y, vx, vy]."""),
    ConfigFile("simulator.yaml", "dra_mppi_ros.simulation.social_force:SIMULATOR_SCHEMA", """\
Social-force crowd (dra_mppi_ros.simulation.social_force), validated by SIMULATOR_SCHEMA.
A scenario's `simulator:` section overrides any of these keys for that scenario.
Sources: libpedsim (C. Gloor) as shipped with pedsim_ros (ped_agent.cpp, ped_waypoint.cpp), the pedsim_ros
simulator's force factors, Helbing & Molnar, Phys. Rev. E 51 (1995), Moussaid et al., Proc. R. Soc. B 276 (2009)."""),
    ConfigFile("scoring.yaml", "dra_mppi_ros.evaluation.config:SCORING_SCHEMA", """\
Offline bag scoring (dra_mppi_ros.evaluation), validated by SCORING_SCHEMA.
The scenario itself (radii, goal, timeout) comes from each bag's /scenario message."""),
    ConfigFile("experiments.yaml", "dra_mppi_ros.experiments.campaign:EXPERIMENTS_SCHEMA", """\
One campaign, scripts/run_paper_experiments (make experiments), one report (RESULTS.md): the paper's part
(scenarios x planners x runs: Tables I and II), the stress part (stress_scenarios x stress_planners x stress_runs:
the stress suite and open space) and one DRA-MPPI run per scenario without pedestrians (free_runs: the reference
of the duration targets), all in one pool interleaved by run index, one --skip-existing resume, one scoring pass.
Validated by EXPERIMENTS_SCHEMA (dra_mppi_ros.experiments.campaign); the targets' thresholds are in
dra_mppi_ros.evaluation.targets. Paths relative to the working directory, except scenarios, stress_scenarios and
planner_config, which are looked up in config/ when not found there.
Time on this 2-core machine (2 processes), measured from a clean clone of 1ff8ada on 2026-12-20: 1600 + 2000 + 14
runs in 54 min and their scoring in 5 min (3587 s, 59.8 min in all). Scaled from earlier measurements by the same
factor (not measured again): --quick (20 runs per cell, both parts) ~12 min, --no-stress (the paper's part)
~30 min, --stress-only ~26 min.
"""),
)


def config_file(name: str) -> ConfigFile:
    """The entry of ``name`` (e.g. ``"planner.yaml"``); KeyError naming the generated files."""
    for entry in CONFIG_FILES:
        if entry.name == name:
            return entry
    raise KeyError("%s is not a generated config file (those are: %s)"
                   % (name, ", ".join(entry.name for entry in CONFIG_FILES)))


def _differing(directory: Optional[str], files: Sequence[ConfigFile]) -> List[Tuple[str, str]]:
    """``(path, rendering)`` of each file in ``directory`` (default: the source tree's ``config/``) that is
    missing or differs from its rendering."""
    directory = source_config_dir() if directory is None else directory
    out = []
    for entry in files:
        path, text = os.path.join(directory, entry.name), entry.render()
        if _read(path) != text:
            out.append((path, text))
    return out


def stale_files(directory: Optional[str] = None, files: Sequence[ConfigFile] = CONFIG_FILES) -> List[str]:
    """Paths of the files in ``directory`` (default: the source tree's ``config/``) that are missing or differ
    from their rendering."""
    return [path for path, _ in _differing(directory, files)]


def write_files(directory: Optional[str] = None, files: Sequence[ConfigFile] = CONFIG_FILES) -> List[str]:
    """Write every file that is missing or differs from its rendering; the paths written."""
    written = []
    for path, text in _differing(directory, files):
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(text)
        written.append(path)
    return written


def _read(path: str) -> Optional[str]:
    try:
        with open(path, encoding="utf-8") as stream:
            return stream.read()
    except FileNotFoundError:
        return None
