"""``make setup``'s system-package check, and config validation errors."""

from __future__ import annotations

import io

import pytest

from dra_mppi_ros.configuration import ConfigError, Field, Schema, load_validated
from dra_mppi_ros.tools import system_packages


def test_not_root_and_missing_prints_the_apt_line_and_fails():
    out = io.StringIO()
    installed = {"ros-core", "catkin"}
    calls = []
    code = system_packages.ensure_packages(
        required=["ros-core", "python3-rospy", "catkin", "ros-std-msgs"],
        is_installed=installed.__contains__, is_root=False, run=calls.append, out=out,
    )
    assert code != 0
    assert "apt-get install -y python3-rospy ros-std-msgs" in out.getvalue()
    assert calls == []  # nothing was run


def test_root_installs_only_what_is_missing():
    installed = {"ros-core"}
    commands = []

    def fake_apt(cmd, env=None):
        commands.append(cmd)
        if cmd[1] == "install":
            installed.update(cmd[-2:])

    code = system_packages.ensure_packages(
        required=["ros-core", "rviz", "xvfb"], is_installed=installed.__contains__, is_root=True,
        run=fake_apt, out=io.StringIO(),
    )
    assert code == 0
    assert commands[0][:2] == ["apt-get", "update"] and commands[1][-2:] == ["rviz", "xvfb"]


def test_nothing_missing_does_nothing():
    assert system_packages.ensure_packages(
        required=["a"], is_installed=lambda name: True, is_root=False, run=pytest.fail, out=io.StringIO()
    ) == 0


def test_required_list_covers_ros_and_message_definitions():
    for name in ("ros-core", "python3-rospy", "ros-message-generation", "ros-geometry-msgs", "catkin", "xvfb"):
        assert name in system_packages.REQUIRED_PACKAGES


SCHEMA = Schema(
    {
        "horizon": Field("int", 20, minimum=1),
        "mode": Field("str", "exact", choices=("exact", "monte_carlo")),
        "weights": Schema({"risk_soft": Field("float", 1.0, minimum=0.0)}),
    }
)


def test_config_misspelt_key_names_the_key_and_the_file(tmp_path):
    path = tmp_path / "planner.yaml"
    path.write_text("horizon: 20\nweights:\n  risk_sof: 3.0\n")
    with pytest.raises(ConfigError) as err:
        load_validated(path, SCHEMA)
    message = str(err.value)
    assert str(path) in message and "weights.risk_sof" in message and "did you mean 'risk_soft'" in message


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("horizon: twenty\n", "horizon: expected an integer"),
        ("horizon: 0\n", "horizon: 0 is below the minimum 1"),
        ("mode: fast\n", "mode: 'fast' is not one of 'exact', 'monte_carlo'"),
        ("weights: 3\n", "weights: expected a mapping"),
        ("horizon: [1\n", "invalid YAML"),
        ("- a\n- b\n", "expected a mapping at the top level"),
    ],
)
def test_config_errors_are_clear(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=fragment.replace("[", r"\[")):
        load_validated(path, SCHEMA)


def test_config_defaults_fill_in():
    assert SCHEMA.validate({"weights": {}}) == {"horizon": 20, "mode": "exact", "weights": {"risk_soft": 1.0}}
