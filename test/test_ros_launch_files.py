"""The launch files parse, start the expected nodes, and give each node parameters its schema accepts."""

from __future__ import annotations

import os
import subprocess

import pytest
import yaml


def dump(ros_env, launch, *args):
    out = subprocess.run(["roslaunch", "--dump-params", "dra_mppi_ros", launch, *args], env=ros_env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    nodes = subprocess.run(["roslaunch", "--nodes", "dra_mppi_ros", launch, *args], env=ros_env,
                           capture_output=True, text=True, timeout=60)
    assert nodes.returncode == 0, nodes.stderr
    return yaml.safe_load(out.stdout), nodes.stdout.split()


def private(params, node):
    prefix = "/%s/" % node
    out = {}
    for key, value in params.items():
        if key.startswith(prefix):
            parts = key[len(prefix):].split("/")
            target = out
            for part in parts[:-1]:
                target = target.setdefault(part, {})
            target[parts[-1]] = value
    return out


@pytest.fixture(scope="module")
def schemas(ros_env):
    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA
    from dra_mppi_ros.ros.predictor_node import PREDICTOR_NODE_SCHEMA
    from dra_mppi_ros.ros.simulator_node import SIMULATOR_NODE_SCHEMA, parse_wait_for
    from dra_mppi_ros.ros.tracker_node import TRACKER_NODE_SCHEMA

    return {"simulator": SIMULATOR_NODE_SCHEMA, "tracker": TRACKER_NODE_SCHEMA,
            "predictor": PREDICTOR_NODE_SCHEMA, "planner": PLANNER_NODE_SCHEMA, "parse_wait_for": parse_wait_for}


@pytest.mark.parametrize("args", [(), ("record:=true", "rviz:=true", "predictor:=markov_chain",
                                       "estimator:=exact", "planner:=vanilla_mppi", "seed:=7")])
def test_sim_launch(ros_env, schemas, args):
    params, nodes = dump(ros_env, "sim.launch", *args)
    expected = ["/simulator", "/tracker", "/predictor", "/planner"]
    if args:
        expected += ["/recorder", "/rviz"]
    assert sorted(nodes) == sorted(expected)
    assert params["/use_sim_time"] is True
    for node in ("simulator", "tracker", "predictor", "planner"):
        values = schemas[node].validate(private(params, node))  # raises on a key the node does not know
        for key in ("config_file", "scenario_file", "planner_config", "tracker_config", "predictor_config"):
            if values.get(key):
                assert os.path.isfile(values[key]), values[key]
    sim = private(params, "simulator")
    waits = dict(schemas["parse_wait_for"](sim["wait_for"]))
    assert "/cmd_vel" in waits and "/pedestrians/detections" in waits
    assert ("/pedestrians/ground_truth" in waits) == bool(args)  # the recorder too, when recording
    if args:
        assert private(params, "predictor")["config"]["name"] == "markov_chain"
        assert private(params, "planner")["config"] == {"planner": "vanilla_mppi", "estimator": "exact"}
        assert sim["seed"] == 7 and sim["planner"] == "vanilla_mppi"
    else:
        assert "config" not in private(params, "predictor")  # the scenario's predictor


@pytest.mark.parametrize("labelled", ["false", "true"])
def test_robot_launch(ros_env, schemas, labelled):
    params, nodes = dump(ros_env, "robot.launch", "labelled:=%s" % labelled, "cmd_vel:=/jackal/cmd_vel")
    assert sorted(nodes) == ["/planner", "/predictor", "/tracker"]
    for node in ("tracker", "predictor", "planner"):
        schemas[node].validate(private(params, node))
    assert private(params, "tracker")["input"] == ("labelled" if labelled == "true" else "unlabelled")
    assert not any(private(params, n).get("use_scenario") for n in ("tracker", "predictor", "planner"))
