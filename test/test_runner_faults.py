"""The runner under faults: outcomes logged as runs finish (a killed campaign keeps them), Ctrl-C stops cleanly,
partial bags never carry the final name, a resume re-runs a reused bag the scorer rejects, output paths are
checked up front."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.evaluation import SCORING_SCHEMA, score_bag
from dra_mppi_ros.evaluation.synthetic import SyntheticRun, linear_pedestrians, straight_robot, write_run_bag
from dra_mppi_ros.experiments import campaign as experiments
from dra_mppi_ros.experiments import runner
from dra_mppi_ros.recording import EVALUATION_TOPICS
from dra_mppi_ros.simulation import closed_loop, world
from dra_mppi_ros.task import Scenario

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SRC = os.path.join(REPO, "src")
NAME = "corridor_4_unimodal"
OUTCOMES = NAME + "_vanilla_mppi_outcomes.jsonl"

#: Imported by every Python process of a campaign started with these hooks on PYTHONPATH (driver and spawned
#: workers): the run with index >= SLOW_FROM sleeps in its 5th simulator step, its bag under construction.
SITECUSTOMIZE = textwrap.dedent('''
    import os
    if os.environ.get("SLOW_FROM") is not None:
        import time
        from dra_mppi_ros.experiments import runner
        from dra_mppi_ros.simulation import world

        state = {"index": -1, "steps": 0}
        run_episode, advance = runner.run_episode, world.SimulatedWorld.advance

        def slow_run_episode(*args, **kwargs):
            state["index"], state["steps"] = kwargs.get("index", 0), 0
            return run_episode(*args, **kwargs)

        def slow_advance(self, command):
            state["steps"] += 1
            if state["index"] >= int(os.environ["SLOW_FROM"]) and state["steps"] == 5:
                time.sleep(300)
            return advance(self, command)

        runner.run_episode = slow_run_episode
        world.SimulatedWorld.advance = slow_advance
''')


@pytest.fixture
def short_scenario(tmp_path):
    data = Scenario.from_yaml(config_path(os.path.join("scenarios", NAME + ".yaml"))).data
    data["timeout"] = 1.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def start_campaign(tmp_path, scenario_file, out, jobs):
    """``scripts/run_experiments`` (3 runs) in its own session; runs 1 and 2 hang in their 5th step."""
    hooks = tmp_path / "hooks"
    hooks.mkdir(exist_ok=True)
    (hooks / "sitecustomize.py").write_text(SITECUSTOMIZE)
    path = [str(hooks)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p] + [SRC]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(path), SLOW_FROM="1")
    command = [sys.executable, os.path.join(REPO, "scripts", "run_experiments"), "--scenario", scenario_file,
               "--planner", "vanilla_mppi", "--runs", "3", "--seed", "5", "--out", str(out), "--jobs", str(jobs),
               "--quiet"]
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)


def _default_sigint() -> None:
    """In the child before exec: SIGINT as in a terminal (an ignored signal would stay ignored across exec,
    whatever an earlier test or library left in this process), so Python installs its KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for_outcome_line(process, log, timeout=90.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail("the campaign ended early (%s): %s" % (process.returncode, process.stderr.read()))
        if os.path.isfile(log) and open(log, "rb").read().count(b"\n") >= 1:
            return
        time.sleep(0.05)
    pytest.fail("no outcome line in %s within %.0f s: an outcome must be logged when its run ends" % (log, timeout))


def group_gone(pgid, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def kill_group(process):
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    process.wait(timeout=30)


def test_finished_runs_survive_kill_9_of_the_driver(tmp_path, short_scenario):
    out = tmp_path / "bags"
    process = start_campaign(tmp_path, short_scenario, out, jobs=1)
    try:
        wait_for_outcome_line(process, str(out / OUTCOMES))
        # run 1 hangs in its 5th step: a bag under construction
        bag = out / (NAME + "_vanilla_mppi_001.bag")
        deadline = time.monotonic() + 60
        while not os.path.exists(str(bag) + ".active") and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(process.pid, signal.SIGKILL)
        assert process.wait(timeout=30) == -signal.SIGKILL
    finally:
        kill_group(process)
    data = (out / OUTCOMES).read_bytes()
    assert data.endswith(b"\n")
    rows = [json.loads(line) for line in data.decode().splitlines()]  # complete lines only
    assert [(r["index"], r["seed"], r["outcome"]) for r in rows] == [(0, 5, "timeout")]
    names = sorted(os.listdir(str(out)))
    assert NAME + "_vanilla_mppi_000.bag" in names
    assert NAME + "_vanilla_mppi_001.bag.active" in names and NAME + "_vanilla_mppi_001.bag" not in names


@pytest.mark.parametrize("jobs", [1, 2])
def test_ctrl_c_stops_cleanly_with_one_line_and_status_130(tmp_path, short_scenario, jobs):
    out = tmp_path / "bags"
    process = start_campaign(tmp_path, short_scenario, out, jobs=jobs)
    try:
        wait_for_outcome_line(process, str(out / OUTCOMES))
        os.killpg(process.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the driver and its workers
        stdout, stderr = process.communicate(timeout=60)
        assert group_gone(process.pid), "workers left running after the driver exited"
    finally:
        kill_group(process)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and stdout == ""
    assert stderr.strip().splitlines() == ["run_experiments: interrupted: 1 of 3 runs finished, outcomes in %s"
                                           % (out / OUTCOMES)], stderr
    rows = [json.loads(line) for line in (out / OUTCOMES).read_text().splitlines()]
    assert [r["index"] for r in rows] == [0]
    assert not os.path.exists(str(out / (NAME + "_vanilla_mppi_001.bag")))


def test_a_bag_under_construction_is_named_active(tmp_path, short_scenario, monkeypatch):
    bag = str(tmp_path / "run.bag")
    seen = []
    advance = world.SimulatedWorld.advance

    def watching(self, command):
        seen.append((os.path.exists(bag + ".active"), os.path.exists(bag)))
        return advance(self, command)

    monkeypatch.setattr(world.SimulatedWorld, "advance", watching)
    outcome = closed_loop.run_episode(short_scenario, seed=1, bag_path=bag, planner="vanilla_mppi")
    assert seen and set(seen) == {(True, False)}  # every step: the partial bag is .bag.active only
    assert os.path.isfile(bag) and not os.path.exists(bag + ".active") and outcome.bag_path == bag
    assert not score_bag(bag, SCORING_SCHEMA.defaults()).failed


def test_a_run_that_raises_leaves_a_failed_bag_never_the_final_name(tmp_path, short_scenario, monkeypatch):
    bag = str(tmp_path / "run.bag")
    steps = []
    advance = world.SimulatedWorld.advance

    def failing(self, command):
        steps.append(1)
        if len(steps) == 5:
            raise RuntimeError("simulated crash in step 5")
        return advance(self, command)

    monkeypatch.setattr(world.SimulatedWorld, "advance", failing)
    with pytest.raises(RuntimeError):
        closed_loop.run_episode(short_scenario, seed=1, bag_path=bag, planner="vanilla_mppi")
    assert os.path.isfile(bag + ".active") and not os.path.exists(bag)

    steps.clear()
    task = dict(scenario=Scenario.from_yaml(short_scenario).data, planner_config=config_path("planner.yaml"),
                planner="vanilla_mppi", estimator=None, seed=1, index=0, bag_path=bag)
    row = runner.run_task(task)
    assert row["outcome"] == "failed" and "simulated crash" in row["error"]
    assert row["bag_path"] == bag + ".failed" and os.path.isfile(bag + ".failed")
    assert not os.path.exists(bag) and not os.path.exists(bag + ".active")


def test_outcome_log_appends_after_a_torn_line_and_compacts(tmp_path):
    log = str(tmp_path / "outcomes.jsonl")
    row = dict(scenario="s", planner="p", index=1, seed=1, outcome="success")
    with open(log, "w") as stream:
        stream.write(json.dumps(dict(row, index=0)) + "\n" + '{"scenario": "s", "planner": "p", "ind')  # killed
    runner.append_durably(log, json.dumps(row) + "\n")
    runner.append_durably(log, json.dumps(dict(row, outcome="collision")) + "\n")  # the same run, again
    rows = runner.read_outcome_log(log)
    assert [(r["index"], r["outcome"]) for r in rows] == [(0, "success"), (1, "success"), (1, "collision")]
    runner.compact_outcome_log(log)
    assert [(r["index"], r["outcome"]) for r in runner.read_outcome_log(log)] == [(0, "success"), (1, "collision")]
    assert sorted(os.listdir(str(tmp_path))) == ["outcomes.jsonl"]


def unscorable_bag(path: str, scenario: Scenario, kind: str) -> None:
    """A bag that opens (complete, indexed) but does not score: without /planner/status, or with a clock that
    jumps back mid-run."""
    t = np.arange(41) / 20.0
    stamps = t.copy()
    topics = list(EVALUATION_TOPICS)
    if kind == "time_reset":
        stamps[20:] -= 0.5
    else:
        topics.remove("/planner/status")
    positions, velocities = linear_pedestrians(t, [1], [[5.0, 2.0]], [[0.0, 0.0]])
    write_run_bag(path, scenario, SyntheticRun(stamps, straight_robot(t, 1.0), np.array([1]), positions,
                                               velocities), topics=topics)


@pytest.mark.parametrize("kind", ["missing_topic", "time_reset"])
def test_resume_reruns_a_reused_bag_that_does_not_score(tmp_path, short_scenario, capsys, kind):
    out = tmp_path / "bags"
    args = ["--runs", "2", "--jobs", "1", "--seed", "3", "--planners", "vanilla_mppi", "--scenarios", short_scenario,
            "--out", str(out), "--results", str(tmp_path / "RESULTS.md"), "--plots", str(tmp_path / "plots"),
            "--no-progress"]
    assert experiments.main(args) == 0
    first = out / NAME / (NAME + "_vanilla_mppi_000.bag")
    second = out / NAME / (NAME + "_vanilla_mppi_001.bag")
    kept = second.read_bytes()
    unscorable_bag(str(first), Scenario.from_yaml(short_scenario).with_run(planner="vanilla_mppi", seed=3, index=0),
                   kind)
    assert score_bag(str(first), SCORING_SCHEMA.defaults()).error_kind == kind
    capsys.readouterr()

    assert experiments.main(args + ["--skip-existing"]) == 0
    err = capsys.readouterr().err
    assert "2 runs (1 scenarios x 1 planners x 2), 1 already there; 1 to run" in err
    assert "[%s]" % kind in err and "1 runs executed (0 failed)" in err
    score = score_bag(str(first), SCORING_SCHEMA.defaults())
    assert score.outcome == "timeout" and score.seed == 3, score.error
    assert second.read_bytes() == kept  # the good bag was reused, not rerun
    assert os.path.isfile(str(first) + ".rejected")  # the rejected bag is kept, not lost
    rows = [json.loads(line) for line in (out / NAME / "outcomes.jsonl").read_text().splitlines()]
    assert [(r["index"], r["outcome"]) for r in rows] == [(0, "timeout"), (1, "timeout")]
    assert "2 runs compared (outcome, goal time, first collided pedestrian): all agree." in (
        tmp_path / "RESULTS.md").read_text()


def test_unwritable_output_folders_exit_2_before_any_run(tmp_path, short_scenario, monkeypatch, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert runner.main(["--scenario", short_scenario, "--planner", "vanilla_mppi", "--out", str(blocker),
                        "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [err.strip()] and "--out" in err and str(blocker) in err

    monkeypatch.setattr(experiments, "run_tasks", lambda *a, **k: pytest.fail("ran despite a bad output path"))
    for option, value in (("--results", str(blocker / "RESULTS.md")), ("--plots", str(blocker / "plots")),
                          ("--out", str(blocker))):
        args = ["--runs", "1", "--planners", "vanilla_mppi", "--scenarios", short_scenario, "--no-progress",
                "--out", str(tmp_path / "bags"), "--results", str(tmp_path / "R.md"), "--plots", str(tmp_path / "p"),
                option, value]
        assert experiments.main(args) == 2
        err = capsys.readouterr().err
        assert err.strip().splitlines() == [err.strip()] and option in err and "Traceback" not in err
