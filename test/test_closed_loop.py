"""Headless closed loop: the paper's 4-pedestrian run with DRA-MPPI, its bag, determinism, collisions.

Closed-loop runs are the expensive tests (each planner step ~ms): five short or single runs in all.
"""

from __future__ import annotations

import copy
import os
import shutil
import subprocess

import pytest
import torch
from rosbags.rosbag1 import Reader

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.recording import EVALUATION_TOPICS, project_typestore
from dra_mppi_ros.simulation.closed_loop import run_episode
from dra_mppi_ros.task import Scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEVEL_SETUP = os.path.join(ROOT, "build", "ws", "devel", "setup.bash")


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def paper_scenario(name="corridor_4_unimodal", **changes):
    data = copy.deepcopy(Scenario.from_yaml(config_path(os.path.join("scenarios", name + ".yaml"))).data)
    for key, value in changes.items():
        if isinstance(value, dict):
            data[key].update(value)
        else:
            data[key] = value
    return Scenario.from_dict(data)


def read_bag(path):
    """{topic: [(bag time ns, raw bytes)]} in file order."""
    out = {}
    with Reader(path) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return out


@pytest.fixture(scope="module")
def free_corridor_time():
    """Goal time of DRA-MPPI in the empty corridor (same scenario, 0 pedestrians)."""
    outcome = run_episode(paper_scenario(pedestrians={"count": 0}), seed=0, planner="dra_mppi")
    assert outcome.outcome == "success"
    return outcome.goal_time


@pytest.fixture(scope="module")
def four_pedestrian_run(tmp_path_factory, free_corridor_time):
    bag = str(tmp_path_factory.mktemp("closed_loop") / "corridor_4_unimodal_dra_mppi_000.bag")
    return run_episode(paper_scenario(), seed=0, bag_path=bag, planner="dra_mppi"), bag


def test_four_pedestrian_dra_mppi_run_reaches_the_goal_safely_and_fast(four_pedestrian_run, free_corridor_time):
    outcome, _ = four_pedestrian_run
    print("free corridor %.2f s, 4 pedestrians %.2f s, wall %.2f s, planner %.1f ms/step"
          % (free_corridor_time, outcome.goal_time, outcome.wall_time, outcome.compute_time_ms))
    assert outcome.outcome == "success" and not outcome.collided
    assert outcome.min_clearance > 0.0
    assert outcome.goal_time <= 1.1 * free_corridor_time
    assert 14.0 < free_corridor_time < 22.0  # 35 m at about 2 m/s


def test_the_bag_holds_every_evaluation_topic_at_its_rate(four_pedestrian_run):
    outcome, bag = four_pedestrian_run
    store = project_typestore()
    msgs = read_bag(bag)
    assert set(msgs) == set(EVALUATION_TOPICS)
    steps, plans = outcome.sim_steps, outcome.planner_steps
    for topic in ("/odom", "/pedestrians/ground_truth", "/pedestrians/detections", "/pedestrians/tracked"):
        assert [s for s, _ in msgs[topic]] == [int(round(k * 0.05e9)) for k in range(steps)], topic
    for topic in ("/pedestrians/predictions", "/cmd_vel", "/planner/status", "/planner/plan"):
        assert [s for s, _ in msgs[topic]] == [int(round(k * 0.2e9)) for k in range(plans)], topic
    assert plans == (steps - 1 + 3) // 4  # a plan every 4th step, none at the final (goal) step
    # Header stamps equal the bag times (sim time), ground truth holds the 4 pedestrians.
    odom = store.deserialize_ros1(msgs["/odom"][-1][1], "nav_msgs/msg/Odometry")
    assert odom.header.stamp.sec * 10**9 + odom.header.stamp.nanosec == msgs["/odom"][-1][0]
    assert odom.pose.pose.position.x >= 34.5 - 1e-9
    truth = store.deserialize_ros1(msgs["/pedestrians/ground_truth"][0][1], "dra_mppi_ros/msg/AgentArray")
    assert len(truth.agents) == 4
    status = store.deserialize_ros1(msgs["/planner/status"][10][1], "dra_mppi_ros/msg/PlannerStatus")
    assert status.planner == "dra_mppi" and status.compute_time > 0.0
    assert status.header.stamp.sec * 10**9 + status.header.stamp.nanosec == msgs["/planner/status"][10][0]
    (scenario_msg,) = msgs["/scenario"]
    recorded = Scenario.from_yaml_text(store.deserialize_ros1(scenario_msg[1], "std_msgs/msg/String").data)
    run = recorded.data["run"]
    assert (run["planner"], run["seed"], run["index"]) == ("dra_mppi", 0, 0)
    assert run["planner_config"]["reference"]["goal"] == [35.0, 0.0]
    assert recorded.data["simulator"]["social_factor"] == 5.0  # effective simulator parameters
    tracked = store.deserialize_ros1(msgs["/pedestrians/tracked"][40][1], "dra_mppi_ros/msg/AgentArray")
    assert len(tracked.agents) >= 3  # the tracker confirmed the pedestrians from noisy detections


def test_the_bag_opens_with_rosbag_info(four_pedestrian_run):
    _, bag = four_pedestrian_run
    if shutil.which("rosbag") is None and not os.path.exists(DEVEL_SETUP):
        pytest.skip("rosbag is not installed and %s is missing: cannot run `rosbag info`" % DEVEL_SETUP)
    source = "source %s && " % DEVEL_SETUP if os.path.exists(DEVEL_SETUP) else ""
    proc = subprocess.run(["bash", "-c", source + "rosbag info " + bag], capture_output=True, text=True, timeout=120)
    if proc.returncode != 0 and "command not found" in proc.stderr:
        pytest.skip("`rosbag` is not available: %s" % proc.stderr.strip())
    assert proc.returncode == 0, proc.stderr
    for topic in EVALUATION_TOPICS:
        assert topic in proc.stdout


def test_same_scenario_and_seed_give_the_same_bag_message_for_message(tmp_path):
    scenario = paper_scenario("corridor_8_unimodal", timeout=2.0)
    bags = []
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        bags.append(str(tmp_path / (name + ".bag")))
        run_episode(scenario, seed=seed, bag_path=bags[-1], planner="dra_mppi", record_compute_time=False)
    first, second, other = (read_bag(b) for b in bags)
    assert first == second
    assert first["/pedestrians/ground_truth"] != other["/pedestrians/ground_truth"]


def test_a_collision_is_detected_recorded_and_optionally_ends_the_run(tmp_path):
    # One pedestrian on the centreline walking at the robot, ignoring it (multimodal, no switches, no noise);
    # the robot cannot turn: the pedestrian walks into it. Closing speed >= 1 m/s from 10 m.
    changes = dict(
        timeout=8.0,
        pedestrians={"count": 1, "model": "multimodal", "switch_probability": 0.0, "noise_std": 0.0,
                     "preferred_speed_mean": 1.0, "preferred_speed_std": 0.0,
                     "spawn": {"forward_fraction": 0.0, "backward_x": [10.0, 10.0], "wall_clearance": 2.9999}},
        planner_overrides={"robot": {"omega_max": 0.0}},
    )
    stop = run_episode(paper_scenario(stop_on_collision=True, **changes), seed=0, bag_path=str(tmp_path / "stop.bag"),
                       planner="vanilla_mppi")
    assert stop.outcome == "collision" and stop.first_collision_id == 0 and stop.collided_ids == [0]
    assert 0.0 < stop.first_collision_time < 9.4 / 1.0
    assert stop.duration == pytest.approx(stop.first_collision_time)  # ended at the collision
    last_odom = read_bag(str(tmp_path / "stop.bag"))["/odom"][-1][0]
    assert last_odom == int(round(stop.first_collision_time * 1e9))
    go_on = run_episode(paper_scenario(**changes), seed=0, planner="vanilla_mppi")
    assert go_on.outcome == "collision" and go_on.first_collision_time == stop.first_collision_time
    assert go_on.duration > go_on.first_collision_time + 1.0 and go_on.min_clearance < 0.0
