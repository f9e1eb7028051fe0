"""run_experiments: parallel runs, one bag each, failures logged while the others go on, exit status."""

from __future__ import annotations

import json
import os

import pytest
import yaml

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.experiments import runner
from dra_mppi_ros.simulation import closed_loop
from dra_mppi_ros.task import Scenario


@pytest.fixture
def short_scenario(tmp_path):
    data = Scenario.from_yaml(config_path(os.path.join("scenarios", "corridor_4_unimodal.yaml"))).data
    data["timeout"] = 1.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_parallel_runs_write_one_bag_each_and_a_summary(short_scenario, tmp_path, capsys):
    out = tmp_path / "bags"
    code = runner.main(["--scenario", short_scenario, "--planner", "vanilla_mppi", "--runs", "2", "--seed", "10",
                        "--out", str(out), "--jobs", "2", "--quiet"])
    assert code == 0
    assert sorted(os.listdir(out)) == ["corridor_4_unimodal_vanilla_mppi_000.bag",
                                       "corridor_4_unimodal_vanilla_mppi_001.bag",
                                       "corridor_4_unimodal_vanilla_mppi_outcomes.jsonl"]
    lines = (out / "corridor_4_unimodal_vanilla_mppi_outcomes.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    assert [(r["index"], r["seed"], r["outcome"]) for r in rows] == [(0, 10, "timeout"), (1, 11, "timeout")]
    assert "2 runs, 0 success, 0 collision, 2 timeout, 0 failed" in capsys.readouterr().out


def test_a_failing_run_is_logged_and_the_others_go_on(short_scenario, tmp_path, monkeypatch, capsys):
    real = closed_loop.run_episode

    def flaky(scenario, planner_config, seed, bag_path, **kwargs):
        if kwargs["index"] == 1:
            open(bag_path, "w").close()  # a partial bag
            raise RuntimeError("simulated failure in run 1")
        return real(scenario, planner_config, seed, bag_path, **kwargs)

    monkeypatch.setattr(runner, "run_episode", flaky)
    out = tmp_path / "bags"
    code = runner.main(["--scenario", short_scenario, "--planner", "vanilla_mppi", "--runs", "3", "--out", str(out),
                        "--quiet"])
    assert code == 1
    names = sorted(os.listdir(out))
    assert "corridor_4_unimodal_vanilla_mppi_000.bag" in names and "corridor_4_unimodal_vanilla_mppi_002.bag" in names
    assert "corridor_4_unimodal_vanilla_mppi_001.bag.failed" in names
    log = (out / "failures.log").read_text()
    assert "run 001 seed 1: RuntimeError: simulated failure in run 1" in log and "Traceback" in log
    captured = capsys.readouterr()
    assert "1 failed" in captured.out and "failures.log" in captured.err


def test_bad_configuration_exits_with_status_2_naming_the_problem(short_scenario, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("pedestrians:\n  cuont: 4\n")
    assert runner.main(["--scenario", str(bad), "--planner", "dra_mppi", "--out", str(tmp_path), "--quiet"]) == 2
    assert "pedestrians.cuont" in capsys.readouterr().err
    assert runner.main(["--scenario", short_scenario, "--planner", "dra_mppi", "--estimator", "crystal_ball",
                        "--out", str(tmp_path), "--quiet"]) == 2
    assert "crystal_ball" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        runner.main(["--scenario", short_scenario, "--planner", "magic", "--out", str(tmp_path)])
