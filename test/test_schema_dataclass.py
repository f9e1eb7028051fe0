"""Defaults written once: the frozen dataclasses of validated config sections take their defaults from the schema."""

from __future__ import annotations

import dataclasses

import pytest

from dra_mppi_ros.configuration import Field, Schema, schema_dataclass
from dra_mppi_ros.dynamics.unicycle import UNICYCLE_SCHEMA, UnicycleLimits
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.social_force import SIMULATOR_SCHEMA, SocialForceParameters
from dra_mppi_ros.simulation.spawn import SPAWN_SCHEMA, SpawnLayout
from dra_mppi_ros.task.scenario import CORRIDOR_SCHEMA

SCHEMA = Schema({"a": Field("float", 1.5, "a"), "b": Field("list", [1.0, 2.0], "b", item="float", length=2)})


@pytest.mark.parametrize("cls, schema, context", [
    (UnicycleLimits, UNICYCLE_SCHEMA, {}),
    (SocialForceParameters, SIMULATOR_SCHEMA, {}),
    (Corridor, CORRIDOR_SCHEMA, {}),
    (SpawnLayout, SPAWN_SCHEMA, {"corridor": Corridor()}),
])
def test_the_shipped_dataclasses_default_to_their_schema(cls, schema, context):
    value = cls(**context)
    defaults = schema.defaults()
    assert dataclasses.is_dataclass(value) and set(defaults) <= {f.name for f in dataclasses.fields(cls)}
    for key, default in defaults.items():
        assert getattr(value, key) == (tuple(default) if isinstance(default, list) else default), key
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(value, next(iter(defaults)), 0)


def test_a_schema_dataclass_takes_the_schemas_defaults_and_refuses_a_second_copy():
    @schema_dataclass(SCHEMA)
    class Good:
        a: float
        b: tuple

    assert Good() == Good(a=1.5, b=(1.0, 2.0)) and Good(a=2.0).a == 2.0
    with pytest.raises(TypeError, match="Twice.a: the default is the schema's"):
        @schema_dataclass(SCHEMA)
        class Twice:
            a: float = 1.5
            b: tuple
    with pytest.raises(TypeError, match="Short lacks the schema's keys b"):
        @schema_dataclass(SCHEMA)
        class Short:
            a: float


def test_a_scenarios_sections_are_typed_views_of_what_it_holds():
    from dra_mppi_ros.task import Scenario

    scenario = Scenario.from_dict({"robot": {"goal": [20.0, 1.0], "radius": 0.4}, "pedestrians": {"count": 3},
                                   "perception": {"labelled": True}, "seed": 7, "name": "typed"})
    assert scenario.robot.goal == (20.0, 1.0) and scenario.robot.radius == 0.4 and scenario.robot.v_ref == 2.0
    assert scenario.pedestrians.count == 3 and scenario.pedestrians.spawn == {}
    assert scenario.perception.labelled and scenario.perception.use_tracker
    assert (scenario.name, scenario.seed, scenario.corridor.walls, scenario.run) == ("typed", 7, True, {})
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.robot.radius = 1.0
    scenario.data["robot"]["radius"] = 0.5  # a view: it shows what the scenario holds now
    assert scenario.robot.radius == 0.5
    assert scenario.with_run(planner="frenet").run == {"planner": "frenet"}
