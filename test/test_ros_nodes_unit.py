"""The ROS layer's pure parts, without a master: markers, scenario -> node configs, status fields, params."""

from __future__ import annotations

import numpy as np
import pytest

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.task import Scenario
from dra_mppi_ros.types import AgentSnapshot, AgentState, MixturePrediction


@pytest.fixture(scope="module")
def ros(ros_env):
    from dra_mppi_ros.ros import markers, params

    return markers, params


def test_relative_cost_colours_run_green_to_red(ros):
    markers, _ = ros
    colours = markers.relative_cost_colours(np.array([3.0, 1.0, 2.0, np.inf]))
    assert colours[1][:3] == (0.0, 1.0, 0.0)  # the best is green
    assert colours[0][:3] == (1.0, 0.0, 0.0)  # the worst finite cost is red
    assert colours[2][:3] == (0.5, 0.5, 0.0)
    assert colours[3][:3] == (1.0, 0.0, 0.0)  # non-finite: as bad as the worst
    assert markers.relative_cost_colours(np.array([5.0, 5.0]))[0][:3] == (0.0, 1.0, 0.0)
    assert markers.relative_cost_colours(np.zeros(0)) == []


def test_ellipse_points_lie_on_the_three_sigma_contour(ros):
    markers, _ = ros
    cov = np.array([[0.09, 0.03], [0.03, 0.04]])
    mean = np.array([2.0, -1.0])
    points = markers.ellipse_points(mean, cov, 3.0, 32)
    d = points - mean
    mahalanobis = np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)
    np.testing.assert_allclose(mahalanobis, 9.0, rtol=1e-9)
    np.testing.assert_allclose(points[0], points[-1])  # closed


def test_planner_markers_cover_plan_samples_predictions_path_walls(ros):
    markers, _ = ros
    states = np.zeros((21, 5))
    states[:, 0] = np.linspace(0, 4, 21)
    top = np.stack([states + [0, dy, 0, 0, 0] for dy in np.linspace(-1, 1, 30)])
    means = np.zeros((2, 2, 20, 2))
    means[..., 0] = np.linspace(10, 6, 20)
    covs = np.tile(np.eye(2) * 0.01, (2, 2, 20, 1, 1))
    pred = MixturePrediction([4, 9], [0.3, 0.3], means, covs, [[0.75, 0.25], [1.0, 0.0]], 0.2, 1.0)
    items = markers.plan_markers(1.0, "odom", states, top, np.arange(30.0))
    items += markers.prediction_markers(1.0, "odom", pred, ellipse_every=5)
    items += markers.reference_markers(1.0, "odom", np.array([[0.0, 0.0], [35.0, 0.0]]))
    items += markers.wall_markers(1.0, "odom", -3.0, 3.0, (-5.0, 40.0), [[0, 0, 1, 1]])
    array = markers.marker_array(items)
    assert array.markers[0].action == array.markers[0].DELETEALL
    by_ns = {}
    for m in array.markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == "odom"
    assert len(by_ns["plan"]) == 1 and len(by_ns["plan"][0].points) == 21
    assert len(by_ns["samples"]) == 30
    # three modes with positive weight (the zero-weight mode of agent 9 is not drawn)
    assert len(by_ns["prediction_mean"]) == 3 and len(by_ns["prediction_3sigma"]) == 3
    # ellipses at steps 4, 9, 14, 19: 4 rings x 24 segments x 2 points
    assert len(by_ns["prediction_3sigma"][0].points) == 4 * 24 * 2
    assert len(by_ns["walls"][0].points) == 6 and len(by_ns["reference"][0].points) == 2
    assert by_ns["samples"][0].color.g == 1.0 and by_ns["samples"][-1].color.r == 1.0


def test_agent_and_robot_markers(ros):
    markers, _ = ros
    snap = AgentSnapshot(2.0, [AgentState(7, [1.0, 2.0], [1.0, 0.0], 0.35)])
    items = markers.agent_markers(snap, "truth")
    assert [m.ns for m in items] == ["truth", "truth_id"]
    assert items[0].scale.x == pytest.approx(0.7) and items[0].pose.position.x == 1.0 and items[1].text == "7"
    robot = markers.robot_marker(2.0, "odom", [3.0, 1.0, 0.5], 0.3)
    assert robot.ns == "robot" and robot.pose.position.x == 3.0


def test_deep_merge_and_core_config_name_the_bad_key(ros, tmp_path):
    _, params = ros
    merged = params.deep_merge({"a": {"b": 1, "c": 2}, "d": 3}, {"a": {"b": 5}})
    assert merged == {"a": {"b": 5, "c": 2}, "d": 3}
    path = tmp_path / "tracker.yaml"
    path.write_text("process_noise_std: 0.5\nmeasurment_noise_std: 0.05\n")
    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    with pytest.raises(ConfigError, match="measurment_noise_std.*did you mean 'measurement_noise_std'"):
        params.core_config({"config_file": str(path)}, TRACKER_SCHEMA.validate, "tracker.yaml")
    path.write_text("process_noise_std: 0.5\n")
    with pytest.raises(ConfigError, match="confirmation_hits: expected an integer"):
        params.core_config({"config_file": str(path), "config": {"confirmation_hits": "three"}},
                           TRACKER_SCHEMA.validate, "tracker.yaml")
    config = params.core_config({"config_file": str(path), "config": {"confirmation_hits": 2}},
                                TRACKER_SCHEMA.validate, "tracker.yaml")
    assert config["confirmation_hits"] == 2 and config["process_noise_std"] == 0.5


def test_shipped_config_files_are_found_and_valid(ros):
    _, params = ros
    from dra_mppi_ros.prediction import PREDICTOR_SCHEMA
    from dra_mppi_ros.tracking import TRACKER_SCHEMA

    for name, schema in (("tracker.yaml", TRACKER_SCHEMA), ("predictor.yaml", PREDICTOR_SCHEMA)):
        assert params.core_config({}, schema.validate, name)


def test_scenario_layer_for_the_predictor_follows_the_runner(ros_env):
    from dra_mppi_ros.prediction import PREDICTOR_SCHEMA
    from dra_mppi_ros.ros.params import core_config
    from dra_mppi_ros.simulation.perception import Perception
    from dra_mppi_ros.task import predictor_layer

    scenario = Scenario.from_dict({
        "perception": {"predictor": "markov_chain", "predictor_overrides": {"noise_std": 0.1, "name": "x"}},
    })
    layer = predictor_layer(scenario)
    config = core_config({}, PREDICTOR_SCHEMA.validate, "predictor.yaml", layer)
    runner = Perception(scenario).predictor.config
    assert config == runner and config["name"] == "markov_chain" and config["noise_std"] == 0.1
    # the launch's overrides win
    config = core_config({"config": {"name": "constant_velocity"}}, PREDICTOR_SCHEMA.validate, "predictor.yaml", layer)
    assert config["name"] == "constant_velocity"


def test_readme_lists_every_node_parameter_with_its_default(ros_env):
    """The README's Nodes section documents each node's parameters with the schema's defaults."""
    import json
    import os
    import re

    from dra_mppi_ros.ros.planner_node import PLANNER_NODE_SCHEMA
    from dra_mppi_ros.ros.predictor_node import PREDICTOR_NODE_SCHEMA
    from dra_mppi_ros.ros.simulator_node import SIMULATOR_NODE_SCHEMA
    from dra_mppi_ros.ros.tracker_node import TRACKER_NODE_SCHEMA

    readme = open(os.path.join(os.path.dirname(__file__), "..", "README.md")).read()
    nodes = readme[readme.index("\n## Nodes"):]
    for node, schema in (("simulator_node", SIMULATOR_NODE_SCHEMA), ("tracker_node", TRACKER_NODE_SCHEMA),
                         ("predictor_node", PREDICTOR_NODE_SCHEMA), ("planner_node", PLANNER_NODE_SCHEMA)):
        section = re.split(r"\n### ", nodes[nodes.index("\n### %s" % node):])[1]
        for key, kind, default, _ in schema.describe():
            row = re.search(r"^\| `~%s` \| (\w+) \| `(.*?)` \|" % re.escape(key), section, re.M)
            assert row, "README: %s does not list ~%s" % (node, key)
            assert row.group(1) == kind, (node, key)
            assert row.group(2) == (json.dumps(default) if not isinstance(default, str) else '"%s"' % default), \
                (node, key, row.group(2), default)


def test_simulated_world_steps_exactly_as_the_headless_runner(ros_env, tmp_path):
    """Replaying the runner's commands through the simulator node's world reproduces its bag step for step."""
    import torch

    from dra_mppi_ros.simulation.closed_loop import run_episode, simulator_config_for
    from dra_mppi_ros.simulation.world import SimulatedWorld
    from dra_mppi_ros.task import planner_config_for

    torch.set_num_threads(1)
    scenario = Scenario.from_dict({"name": "parity", "timeout": 2.0, "seed": 5, "pedestrians": {"count": 3},
                                   "planner_overrides": {"num_samples": 24, "horizon": 8, "top_samples": 5}})
    bag = tmp_path / "headless.bag"
    run_episode(scenario, bag_path=str(bag))
    from rosbags.highlevel import AnyReader

    odom, truth, commands = [], [], []
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/odom":
                odom.append([msg.pose.pose.position.x, msg.pose.pose.position.y, msg.twist.twist.linear.x])
            elif conn.topic == "/pedestrians/ground_truth":
                truth.append([[a.pose.position.x, a.pose.position.y] for a in msg.agents])
            elif conn.topic == "/cmd_vel":
                commands.append((t * 1e-9, msg.linear.x, msg.angular.z))
    world = SimulatedWorld.from_planner_config(
        scenario, simulator_config_for(scenario), planner_config_for(scenario), 5
    )
    command = (0.0, 0.0)
    assert len(odom) == 41 and len(commands) == 10
    for k in range(len(odom)):
        t = k * world.dt
        observed, _ = world.observe(t)
        np.testing.assert_allclose([world.state[0], world.state[1], world.state[3]], odom[k], atol=1e-9)
        np.testing.assert_allclose([a.position for a in observed.agents], truth[k], atol=1e-9)
        for stamp, v, w in commands:
            if abs(stamp - t) < 1e-6:
                command = (v, w)
        world.advance(command)
    assert odom[-1][0] > 0.5  # the robot did move
