"""The simulator's checks of a scenario's crowd sections, and the loader everything that simulates uses.

:class:`~dra_mppi_ros.task.Scenario` validates the run contract (schema, the task's geometry); the
crowd's own sections mean something only to the simulator, so they are checked here: the spawn layout
(``pedestrians.spawn``) is valid and holds ``pedestrians.count`` pedestrians
(:meth:`~.spawn.SpawnLayout.capacity`), the ``simulator`` overrides are valid social-force parameters,
and a circle crossing has unimodal (social-force) walkers. Errors name the scenario's keys and the file.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Union

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.social_force import SIMULATOR_SCHEMA
from dra_mppi_ros.simulation.spawn import SpawnLayout
from dra_mppi_ros.task import Scenario


def check_crowd(scenario: Scenario, source: str = "") -> None:
    """Raise :class:`ConfigError` (prefixed with ``source``) when the crowd sections of ``scenario`` are invalid."""
    values = scenario.data
    try:
        c = values["corridor"]
        robot = values["robot"]
        corridor = Corridor(c["x_min"], c["x_max"], c["y_min"], c["y_max"], c["walls"])
        peds = values["pedestrians"]
        layout = SpawnLayout.from_config(peds["spawn"], corridor, (robot["start"][0], robot["start"][1]),
                                         robot_goal=(robot["goal"][0], robot["goal"][1]))
        if layout.circle and peds["model"] == "multimodal":
            raise ConfigError("pedestrians.model: multimodal walkers follow the corridor's x axis; "
                              "pedestrians.spawn.pattern circle_crossing needs pedestrians.model unimodal")
        SIMULATOR_SCHEMA.validate(dict(values["simulator"] or {}), where="simulator")
        capacity = layout.capacity()
        if capacity is not None and peds["count"] > capacity:
            raise ConfigError("pedestrians.count: %d %s" % (peds["count"], layout.capacity_text(capacity)))
    except ConfigError as exc:
        if source:
            raise ConfigError("%s: %s" % (source, exc)) from None
        raise


def load_scenario(source: Union[Scenario, str, os.PathLike, Mapping[str, Any]]) -> Scenario:
    """A scenario to simulate: from a file, a mapping or a :class:`Scenario`, with :func:`check_crowd` done."""
    if isinstance(source, Scenario):
        scenario, where = source, ""
    elif isinstance(source, Mapping):
        scenario, where = Scenario.from_dict(dict(source)), ""
    else:
        where = os.fspath(source)
        scenario = Scenario.from_yaml(where)
    check_crowd(scenario, where)
    return scenario
