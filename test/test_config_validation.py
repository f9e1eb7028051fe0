"""Scenario and config validation: the task's geometry, the timeout, the crowd's size, duplicate YAML keys.

Every error is a ConfigError that names the key the user wrote (``corridor.y_min``, ``pedestrians.count``)
and the file (or topic) it came from.
"""

from __future__ import annotations

import glob
import os
import re

import numpy as np
import pytest
import yaml

from dra_mppi_ros.configuration import ConfigError, config_path, load_validated, load_yaml
from dra_mppi_ros.planning.config import PLANNER_SCHEMA
from dra_mppi_ros.simulation.checks import load_scenario
from dra_mppi_ros.simulation.crowd import Crowd
from dra_mppi_ros.task import Scenario

CONFIG_DIR = os.path.dirname(config_path("planner.yaml"))
SHIPPED = sorted(glob.glob(os.path.join(CONFIG_DIR, "*.yaml")) + glob.glob(os.path.join(CONFIG_DIR, "*", "*.yaml")))


def write_scenario(tmp_path, data, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


# ---- the robot's task lies in the corridor -----------------------------------------------------------------

@pytest.mark.parametrize("key, value, axis, bound", [
    ("start", [-6.0, 0.0, 0.0], "x", "corridor.x_min"),
    ("start", [41.0, 0.0, 0.0], "x", "corridor.x_max"),
    ("start", [0.0, 3.5, 0.0], "y", "corridor.y_max"),
    ("start", [0.0, -3.5, 0.0], "y", "corridor.y_min"),
    ("goal", [45.0, 0.0], "x", "corridor.x_max"),
    ("goal", [-5.5, 0.0], "x", "corridor.x_min"),
    ("goal", [35.0, 4.0], "y", "corridor.y_max"),
    ("goal", [35.0, -3.01], "y", "corridor.y_min"),
])
def test_start_or_goal_outside_the_corridor_is_rejected_naming_key_and_file(tmp_path, key, value, axis, bound):
    path = write_scenario(tmp_path, {"robot": {key: value}})
    with pytest.raises(ConfigError) as info:
        Scenario.from_yaml(path)
    message = str(info.value)
    assert message.startswith(path + ": ")
    assert "robot.%s: %s = %r is outside the corridor" % (key, axis, value[0 if axis == "x" else 1]) in message
    assert bound in message
    with pytest.raises(ConfigError, match=r"^/scenario: robot\.%s" % key):
        Scenario.from_yaml_text(yaml.safe_dump({"robot": {key: value}}))
    on_edge = list(value)
    on_edge[0 if axis == "x" else 1] = Scenario.from_dict({}).data["corridor"][bound.split(".")[1]]
    assert Scenario.from_dict({"robot": {key: on_edge}}).data["robot"][key] == on_edge  # the edge is inside


def test_inverted_corridor_names_the_scenario_key_not_the_planner_boundary(tmp_path):
    path = write_scenario(tmp_path, {"corridor": {"y_min": 3.0, "y_max": -3.0}})
    with pytest.raises(ConfigError) as info:
        Scenario.from_yaml(path)
    message = str(info.value)
    assert message.startswith(path + ": corridor.y_min: 3.0 must be below corridor.y_max -3.0")
    assert "boundary" not in message
    with pytest.raises(ConfigError, match=r"corridor\.x_min: 40\.0 must be below corridor\.x_max 40\.0"):
        Scenario.from_dict({"corridor": {"x_min": 40.0}})


@pytest.mark.parametrize("timeout", [0, 0.0, -1.0, -60])
def test_timeout_must_be_positive(tmp_path, timeout):
    path = write_scenario(tmp_path, {"timeout": timeout})
    with pytest.raises(ConfigError, match=r"^%s: timeout: .* must be above 0" % re.escape(path)):
        Scenario.from_yaml(path)
    assert Scenario.from_dict({"timeout": 0.05}).data["timeout"] == 0.05


def test_bad_spawn_layout_is_rejected_at_load_naming_key_and_file(tmp_path):
    path = write_scenario(tmp_path, {"pedestrians": {"spawn": {"wall_clearance": 3.0}}})
    with pytest.raises(ConfigError, match=r"^%s: pedestrians\.spawn\.wall_clearance: 3\.0 leaves no room"
                       % re.escape(path)):
        load_scenario(path)
    path = write_scenario(tmp_path, {"pedestrians": {"spawn": {"forward_x": [15.0, 3.0]}}})
    with pytest.raises(ConfigError, match=r"^%s: pedestrians\.spawn\.forward_x: lower bound" % re.escape(path)):
        load_scenario(path)


# ---- the corridor holds the crowd ----------------------------------------------------------------------------

#: A small corridor: lanes y in [-1, 1] (3 rows of a 1 m lattice), +x walkers in x [3, 6] (4 columns),
#: -x walkers in x [5, 9] (5 columns, 2 shared): 12 spots for +x walkers, 15 for -x walkers, 21 in all. With
#: forward_fraction 0.5 a crowd of 21 splits 10 / 11 and fits; 22 splits 11 / 11 but needs 22 spots.
SMALL = {
    "corridor": {"x_min": -5.0, "x_max": 12.0, "y_min": -1.5, "y_max": 1.5},
    "robot": {"start": [0.0, 0.0, 0.0], "goal": [10.0, 0.0]},
    "pedestrians": {"spawn": {"forward_x": [3.0, 6.0], "backward_x": [5.0, 9.0], "wall_clearance": 0.5,
                              "min_separation": 1.0, "robot_clearance": 2.0}},
}
SMALL_CAPACITY = 21


def small(count, **spawn):
    data = {key: dict(value) for key, value in SMALL.items()}
    data["pedestrians"] = {"count": count, "spawn": dict(SMALL["pedestrians"]["spawn"], **spawn)}
    return data


def assert_spawn_is_valid(scenario, crowd):
    layout = crowd.layout  # the validated spawn values, defaults filled in
    positions = crowd.positions
    assert positions.shape == (scenario.data["pedestrians"]["count"], 2)
    distance = np.linalg.norm(positions[:, None] - positions[None], axis=2) + np.eye(len(positions)) * 1e9
    assert distance.min() >= layout.min_separation - 1e-9
    assert np.all(np.linalg.norm(positions - scenario.start[:2], axis=1) >= layout.robot_clearance - 1e-9)
    c = scenario.data["corridor"]
    y = positions[:, 1]
    assert np.all(y >= c["y_min"] + layout.wall_clearance - 1e-9)
    assert np.all(y <= c["y_max"] - layout.wall_clearance + 1e-9)
    for sign, (low, high) in ((1.0, layout.forward_x), (-1.0, layout.backward_x)):
        x = positions[crowd.directions == sign, 0]
        assert np.all((x >= low - 1e-9) & (x <= high + 1e-9))


def test_too_many_pedestrians_are_rejected_at_load_naming_key_bound_and_file(tmp_path):
    path = write_scenario(tmp_path, small(SMALL_CAPACITY + 1))
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(path + ": pedestrians.count: 22 pedestrians do not fit")
    assert "at most 21" in message and "min_separation" in message and "corridor.y_min" in message


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_largest_allowed_crowd_spawns_with_every_separation_kept(seed):
    scenario = Scenario.from_dict(small(SMALL_CAPACITY))
    assert_spawn_is_valid(scenario, Crowd.from_scenario(scenario, rng=seed))


def test_the_papers_corridor_bound_is_met_by_the_spawn():
    # 6 m corridor, lanes y in [-2.4, 2.4]: 5 rows; +x walkers x in [3, 15]: 13 columns = 65 spots, so at
    # forward_fraction 0.5 a crowd of 130 (65 + 65) is the largest; 131 would need 66 +x walkers.
    with pytest.raises(ConfigError, match=r"pedestrians\.count: 131 .* at most 130"):
        load_scenario({"pedestrians": {"count": 131}})
    scenario = Scenario.from_dict({"pedestrians": {"count": 130}})
    assert_spawn_is_valid(scenario, Crowd.from_scenario(scenario, rng=0))


def test_robot_clearance_and_forward_fraction_enter_the_bound():
    # All walkers -x (backward_x [5, 9]: 15 spots); with a robot clearance of 6 m from (0, 0) the columns
    # x = 5 (rows y = -1, 0, 1: distances 5.1, 5, 5.1) are excluded too: 12 spots.
    with pytest.raises(ConfigError, match="at most 15"):
        load_scenario(small(16, forward_fraction=0.0))
    with pytest.raises(ConfigError, match="at most 12"):
        load_scenario(small(13, forward_fraction=0.0, robot_clearance=6.0))
    scenario = Scenario.from_dict(small(12, forward_fraction=0.0, robot_clearance=6.0))
    assert_spawn_is_valid(scenario, Crowd.from_scenario(scenario, rng=4))


def test_a_crowd_over_the_bound_is_refused_at_spawn_too():
    data = Scenario.from_dict(small(SMALL_CAPACITY)).data
    data["pedestrians"]["count"] = SMALL_CAPACITY + 5  # bypassing from_dict's validation
    with pytest.raises(ConfigError, match=r"pedestrians\.count: 26 .* at most 21"):
        Crowd.from_scenario(Scenario(data), rng=0)


def test_the_crowd_is_the_simulators_to_check_not_the_run_contracts(tmp_path):
    # A recorded /scenario is read back as it was (the scorer and the robot's nodes do not simulate), so the
    # contract accepts a crowd that does not fit; everything that simulates loads with load_scenario.
    over = small(SMALL_CAPACITY + 1)
    assert Scenario.from_dict(over).data["pedestrians"]["count"] == SMALL_CAPACITY + 1
    with pytest.raises(ConfigError, match=r"pedestrians\.count: 22 .* at most 21"):
        load_scenario(over)
    path = write_scenario(tmp_path, {"simulator": {"gamma": -1.0}})
    with pytest.raises(ConfigError, match=r"^%s: simulator\.gamma: -1\.0 is below" % re.escape(path)):
        load_scenario(path)
    assert load_scenario(Scenario.from_dict(small(SMALL_CAPACITY))).data["pedestrians"]["count"] == SMALL_CAPACITY


# ---- duplicate keys ------------------------------------------------------------------------------------------

def test_duplicate_top_level_key_in_a_scenario_file_names_key_line_and_file(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: dup\ntimeout: 60.0\nseed: 1\ntimeout: 0.5\n")
    with pytest.raises(ConfigError) as info:
        Scenario.from_yaml(str(path))
    assert str(info.value).startswith("%s: line 4: duplicate key 'timeout' (first at line 2)" % path)


def test_duplicate_nested_key_in_a_scenario_file_names_the_dotted_key(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("pedestrians:\n  count: 4\n  model: unimodal\n  count: 8\nrobot:\n  v_ref: 2.0\n")
    with pytest.raises(ConfigError, match=r"dup\.yaml: line 4: duplicate key 'pedestrians\.count' \(first at line 2\)"):
        Scenario.from_yaml(str(path))


def test_duplicate_key_on_the_scenario_topic_names_the_topic():
    text = Scenario.from_dict({}).to_yaml() + "robot:\n  v_ref: 1.0\n"
    line = text.count("\n") - 1
    first = text.splitlines().index("robot:") + 1
    with pytest.raises(ConfigError, match=r"^/scenario: line %d: duplicate key 'robot' \(first at line %d\)"
                       % (line, first)):
        Scenario.from_yaml_text(text)
    with pytest.raises(ConfigError, match=r"^/sim/scenario: line 1, column 20: duplicate key 'robot\.radius'"):
        Scenario.from_yaml_text("robot: {radius: 1, radius: 2}\n", source="/sim/scenario")


def test_duplicate_keys_in_a_planner_file(tmp_path):
    with open(config_path("planner.yaml")) as stream:
        lines = stream.read().splitlines()
    horizon = next(i for i, text in enumerate(lines) if text.startswith("horizon:"))
    v_max = next(i for i, text in enumerate(lines) if text.strip().startswith("v_max:"))
    path = tmp_path / "planner.yaml"
    path.write_text("\n".join(lines + ["horizon: 5"]) + "\n")
    with pytest.raises(ConfigError, match=r"planner\.yaml: line %d: duplicate key 'horizon' \(first at line %d\)"
                       % (len(lines) + 1, horizon + 1)):
        load_validated(str(path), PLANNER_SCHEMA)
    nested = lines[: v_max + 1] + ["  v_max: 9.0"] + lines[v_max + 1:]
    path.write_text("\n".join(nested) + "\n")
    with pytest.raises(ConfigError, match=r"line %d: duplicate key 'robot\.v_max' \(first at line %d\)"
                       % (v_max + 2, v_max + 1)):
        load_yaml(str(path))


@pytest.mark.parametrize("path", SHIPPED, ids=[os.path.relpath(p, CONFIG_DIR) for p in SHIPPED])
def test_every_shipped_config_loads_and_rejects_a_duplicated_key(tmp_path, path):
    assert load_yaml(path)
    if os.path.dirname(path) != CONFIG_DIR:
        load_scenario(path)  # the contract and the crowd sections
    with open(path) as stream:
        lines = stream.read().splitlines()
    top = next(i for i, text in enumerate(lines) if re.match(r"^\w+:", text))
    key = lines[top].split(":")[0]
    copy = tmp_path / os.path.basename(path)
    copy.write_text("\n".join(lines + [lines[top]]) + "\n")
    with pytest.raises(ConfigError, match=r"^%s: line %d: duplicate key '%s' \(first at line %d\)"
                       % (re.escape(str(copy)), len(lines) + 1, key, top + 1)):
        load_yaml(str(copy))
