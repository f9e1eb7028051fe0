"""The Ray backend on a real two-node Ray cluster on this machine (``ray.cluster_utils.Cluster``, 127.0.0.1, one CPU
per node): the same bags and outcome rows as the local pool, a run that raises or whose worker is killed is tried
again, a resume skips finished runs, scoring gives the same CSV, Ctrl-C cancels the outstanding tasks; and a
local Ray instance started by ``run_experiments --backend ray`` itself.

Ray starts slowly: one cluster serves the whole module, and this process stays connected to it, so the
campaigns run here share warm workers. Faults are injected in the cluster's workers by a ``sitecustomize`` on
their PYTHONPATH: ``run_episode`` of run ``i`` raises, kills its worker or sleeps (once) when the file
``raise-i`` / ``kill-i`` / ``sleep-i`` exists in the fault folder (it removes the file first).
"""

from __future__ import annotations

import importlib.util
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest
import yaml

from dra_mppi_ros.configuration import config_path
from dra_mppi_ros.experiments import campaign as experiments
from dra_mppi_ros.experiments import runner
from dra_mppi_ros.experiments import score_bags as cli
from dra_mppi_ros.experiments.backends import BackendError, FileData, RayBackend
from dra_mppi_ros.task import Scenario

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                                reason="ray cannot be imported (pip install ray==2.61.0; make setup installs it)")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SRC = os.path.join(REPO, "src")
NAME = "corridor_4_unimodal"
PLANNER = "vanilla_mppi"
OUTCOMES = "%s_%s_outcomes.jsonl" % (NAME, PLANNER)
SEED = 20
#: Ray resolves 127.0.0.1 to the machine's interface address unless it runs as "local Ray only" (read when ray
#: is imported, so ray is imported only after this is set): the cluster, its workers and every driver then
#: stay on the loopback interface.
LOOPBACK_ONLY = dict(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_USAGE_STATS_ENABLED="0")

SITECUSTOMIZE = textwrap.dedent('''
    import os
    import sys

    FAULTS = os.environ.get("DRA_TEST_FAULTS")
    if FAULTS:
        import importlib.abc
        import importlib.machinery

        def _faulty(run_episode):
            def run(*args, **kwargs):
                index = kwargs.get("index", 0)
                for action in ("raise", "kill", "sleep"):
                    try:
                        os.remove(os.path.join(FAULTS, "%s-%d" % (action, index)))
                    except FileNotFoundError:
                        continue
                    if action == "raise":
                        raise RuntimeError("injected failure in run %d" % index)
                    if action == "kill":
                        os.kill(os.getpid(), 9)
                    import time
                    time.sleep(300)
                return run_episode(*args, **kwargs)
            return run

        class _PatchClosedLoop(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name != "dra_mppi_ros.simulation.closed_loop":
                    return None
                spec = importlib.machinery.PathFinder.find_spec(name, path)
                if spec is None:
                    return None
                execute = spec.loader.exec_module

                def exec_module(module):
                    execute(module)
                    module.run_episode = _faulty(module.run_episode)

                spec.loader.exec_module = exec_module
                return spec

        sys.meta_path.insert(0, _PatchClosedLoop())
''')


class Cluster:
    def __init__(self, address, faults):
        self.address = address
        self.faults = faults

    def fault(self, action, index):
        open(os.path.join(self.faults, "%s-%d" % (action, index)), "w").close()

    def clear_faults(self):
        for name in os.listdir(self.faults):
            os.remove(os.path.join(self.faults, name))


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    saved = dict(os.environ)
    os.environ.update(LOOPBACK_ONLY)
    nodes = None
    try:
        import ray
        from ray._private import ray_constants
        from ray.cluster_utils import Cluster as RayCluster

        if ray_constants.ENABLE_RAY_CLUSTER:
            pytest.fail("ray was imported before RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 was set: Ray would leave the "
                        "loopback interface")
        root = tmp_path_factory.mktemp("ray")
        hooks, faults = root / "hooks", root / "faults"
        hooks.mkdir()
        faults.mkdir()
        (hooks / "sitecustomize.py").write_text(SITECUSTOMIZE)
        path = [str(hooks)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p] + [SRC]
        node_env = dict(PYTHONPATH=os.pathsep.join(path), DRA_TEST_FAULTS=str(faults), OMP_NUM_THREADS="1",
                        MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        os.environ.update(node_env)  # the nodes' processes (and so their workers) inherit it; this one does not
        try:
            nodes = RayCluster(initialize_head=True, head_node_args=dict(
                num_cpus=1, node_ip_address="127.0.0.1", include_dashboard=False))
            nodes.add_node(num_cpus=1, node_ip_address="127.0.0.1")
            nodes.wait_for_nodes()
        finally:
            for key in node_env:
                if key in saved:
                    os.environ[key] = saved[key]
                else:
                    os.environ.pop(key, None)
        ray.init(address=nodes.address, logging_level=logging.WARNING, log_to_driver=False)
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        yield Cluster(nodes.address, str(faults))
    finally:
        if "ray" in sys.modules and sys.modules["ray"] is not None:
            sys.modules["ray"].shutdown()
        if nodes is not None:
            nodes.shutdown()
        os.environ.clear()
        os.environ.update(saved)


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    data = Scenario.from_yaml(config_path(os.path.join("scenarios", NAME + ".yaml"))).data
    data["timeout"] = 1.0  # 20 steps: a run takes a fraction of a second
    path = tmp_path_factory.mktemp("scenario") / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def campaign_args(scenario, out, runs, seed=SEED, *extra):
    return ["--scenario", scenario, "--planner", PLANNER, "--runs", str(runs), "--seed", str(seed), "--out",
            str(out), "--no-compute-time", "--quiet"] + list(extra)


def bag(out, index):
    return os.path.join(str(out), runner.bag_name(NAME, PLANNER, index))


def read_bytes(path):
    with open(path, "rb") as stream:
        return stream.read()


def rows(path):
    """Outcome rows without what depends on the machine (wall time, measured compute time) or the folder."""
    result = []
    for row in runner.read_outcome_log(str(path)):
        row = {k: v for k, v in row.items() if k not in ("wall_time", "compute_time_ms")}
        row["bag_path"] = os.path.basename(row["bag_path"])
        result.append(row)
    return result


@pytest.fixture(scope="module")
def campaigns(cluster, short_scenario, tmp_path_factory):
    """The same 6 runs on the local pool (2 processes) and on the cluster: (local folder, Ray folder)."""
    root = tmp_path_factory.mktemp("campaigns")
    local, distributed = root / "local", root / "ray"
    assert runner.main(campaign_args(short_scenario, local, 6, SEED, "--jobs", "2")) == 0
    assert runner.main(campaign_args(short_scenario, distributed, 6, SEED, "--backend", "ray", "--address",
                                     cluster.address)) == 0
    return local, distributed


def test_a_campaign_on_two_nodes_gives_the_local_pools_bags_byte_for_byte(campaigns):
    local, distributed = campaigns
    names = ["%s_%s_%03d.bag" % (NAME, PLANNER, i) for i in range(6)]
    assert sorted(os.listdir(str(distributed))) == sorted(names + [OUTCOMES])
    for name in names:
        assert read_bytes(str(distributed / name)) == read_bytes(str(local / name)), name
    assert rows(distributed / OUTCOMES) == rows(local / OUTCOMES)
    assert [r["index"] for r in rows(distributed / OUTCOMES)] == list(range(6))


def test_with_shared_out_the_workers_write_the_bags_in_place(cluster, campaigns, short_scenario, tmp_path,
                                                           monkeypatch):
    local, _ = campaigns
    monkeypatch.chdir(str(tmp_path))
    code = runner.main(campaign_args(short_scenario, "bags", 2, SEED, "--backend", "ray", "--address", cluster.address,
                                     "--shared-out"))  # a relative --out: the workers get absolute paths
    assert code == 0
    for i in range(2):
        assert read_bytes(bag(tmp_path / "bags", i)) == read_bytes(bag(local, i))
    logged = runner.read_outcome_log(str(tmp_path / "bags" / OUTCOMES))
    assert [r["bag_path"] for r in logged] == [bag(tmp_path / "bags", i) for i in range(2)]


def test_a_run_that_raises_once_is_tried_again_and_large_bags_travel_in_chunks(cluster, campaigns, short_scenario,
                                                                              tmp_path):
    import ray

    local, _ = campaigns
    piece = FileData(os.urandom(100000)).split(16384, ray.put)  # the transport itself: 7 object-store chunks
    assert len(piece.chunks) == 7
    piece.write(str(tmp_path / "copy"))
    assert read_bytes(str(tmp_path / "copy")) == b"".join(ray.get(piece.chunks))

    out = tmp_path / "bags"
    out.mkdir()
    configs = runner.task_configs(None)
    tasks = [dict(scenario=Scenario.from_yaml(short_scenario).data, planner=PLANNER, estimator=None, seed=SEED + i,
                  index=i, bag_path=bag(out, i), record_compute_time=False, **configs) for i in range(3)]
    log = runner.OutcomeLog(lambda outcome: str(out / OUTCOMES), str(out / "failures.log"), str(out / OUTCOMES))
    cluster.fault("raise", 1)
    try:
        with RayBackend(address=cluster.address, chunk_bytes=16384) as backend:  # each bag in ~7 chunks
            outcomes = runner.run_tasks(tasks, 1, progress=False, log=log, backend=backend)
    finally:
        cluster.clear_faults()
    assert sorted((o["index"], o["outcome"]) for o in outcomes) == [(0, "timeout"), (1, "timeout"), (2, "timeout")]
    failures = (out / "failures.log").read_text()
    assert "run 001 seed %d: RuntimeError: injected failure in run 1 (attempt 1 of 2, tried again)" % (SEED + 1) \
        in failures and "Traceback" in failures
    assert sorted(os.listdir(str(out))) == sorted([os.path.basename(bag(out, i)) for i in range(3)]
                                                  + [OUTCOMES, "failures.log"])
    for i in range(3):
        assert read_bytes(bag(out, i)) == read_bytes(bag(local, i))
    assert [r["index"] for r in rows(out / OUTCOMES)] == [0, 1, 2]


def test_a_killed_worker_is_survived(cluster, campaigns, short_scenario, tmp_path):
    local, _ = campaigns
    out = tmp_path / "bags"
    cluster.fault("kill", 2)
    try:
        code = runner.main(campaign_args(short_scenario, out, 4, SEED, "--backend", "ray", "--address",
                                         cluster.address))
    finally:
        cluster.clear_faults()
    assert code == 0
    failures = (out / "failures.log").read_text()
    assert "run 002 seed %d: WorkerCrashedError" % (SEED + 2) in failures and "attempt 1 of 2, tried again" in failures
    for i in range(4):
        assert read_bytes(bag(out, i)) == read_bytes(bag(local, i))
    assert [(r["index"], r["outcome"]) for r in rows(out / OUTCOMES)] == [(i, "timeout") for i in range(4)]


def test_resume_on_ray_skips_the_finished_runs(cluster, short_scenario, tmp_path, capsys):
    out = tmp_path / "bags"
    args = ["--runs", "2", "--seed", "3", "--planners", PLANNER, "--scenarios", short_scenario, "--out", str(out),
            "--results", str(tmp_path / "RESULTS.md"), "--plots", str(tmp_path / "plots"), "--no-progress",
            "--backend", "ray", "--address", cluster.address]
    assert experiments.main(args) == 0
    first, second = out / NAME / os.path.basename(bag(out, 0)), out / NAME / os.path.basename(bag(out, 1))
    kept, kept_time = first.read_bytes(), first.stat().st_mtime_ns
    second.unlink()
    capsys.readouterr()

    assert experiments.main(args + ["--skip-existing"]) == 0
    err = capsys.readouterr().err
    assert "2 runs (1 scenarios x 1 planners x 2), 1 already there; 1 to run" in err and "on Ray (" in err
    assert "1 runs executed (0 failed)" in err
    assert first.read_bytes() == kept and first.stat().st_mtime_ns == kept_time  # reused, not rerun
    assert second.is_file()
    rows_now = [json.loads(line) for line in (out / NAME / "outcomes.jsonl").read_text().splitlines()]
    assert [(r["index"], r["seed"], r["outcome"]) for r in rows_now] == [(0, 3, "timeout"), (1, 4, "timeout")]
    assert "2 runs compared (outcome, goal time, first collided pedestrian): all agree." in (
        tmp_path / "RESULTS.md").read_text()


def test_score_bags_on_ray_writes_the_local_csv(cluster, campaigns, tmp_path):
    _, distributed = campaigns
    (distributed / "unfinished.bag.active").write_bytes(read_bytes(bag(distributed, 0)))  # an error row too
    outputs = {}
    try:
        for backend in ("local", "ray"):
            csv = tmp_path / ("%s.csv" % backend)
            extra = ["--address", cluster.address] if backend == "ray" else ["--jobs", "1"]  # no fork here
            code = cli.main([str(distributed), "--csv", str(csv), "--no-progress", "--backend", backend] + extra)
            assert code == 1  # the .bag.active is an error row
            outputs[backend] = csv.read_text()
    finally:
        (distributed / "unfinished.bag.active").unlink()
    assert outputs["ray"] == outputs["local"]
    assert outputs["ray"].count("\n") == 8 and "unfinished" in outputs["ray"]  # header, 6 runs, 1 error row


def test_ctrl_c_cancels_the_outstanding_tasks_with_one_line_and_status_130(cluster, short_scenario, tmp_path,
                                                                            capfd):
    out = tmp_path / "bags"
    cluster.fault("sleep", 1)
    cluster.fault("sleep", 2)  # both CPUs of the cluster then hold a run that would sleep 300 s

    def interrupt_after_the_first_outcome():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            path = out / OUTCOMES
            if path.is_file() and path.read_bytes().count(b"\n") >= 1:
                time.sleep(0.5)
                os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C: KeyboardInterrupt in the driver
                return
            time.sleep(0.05)

    watcher = threading.Thread(target=interrupt_after_the_first_outcome, daemon=True)
    capfd.readouterr()
    # Ctrl-C as in a terminal, whatever an earlier test (or a library it loaded) left SIGINT set to
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    watcher.start()
    try:
        code = runner.main(campaign_args(short_scenario, out, 3, SEED, "--backend", "ray", "--address",
                                         cluster.address))
    finally:
        watcher.join(timeout=130)
        cluster.clear_faults()
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
    err = capfd.readouterr().err
    assert code == 130, "SIGINT was %r before the test" % (previous,)
    assert err.strip().splitlines() == ["run_experiments: interrupted: 1 of 3 runs finished, outcomes in %s"
                                        % (out / OUTCOMES)], err
    assert [r["index"] for r in rows(out / OUTCOMES)] == [0]
    assert not any(name.endswith(".bag") and name != os.path.basename(bag(out, 0)) for name in os.listdir(str(out)))

    began = time.monotonic()  # the sleeping tasks were cancelled: both CPUs take new runs at once
    assert runner.main(campaign_args(short_scenario, tmp_path / "after", 2, SEED, "--backend", "ray", "--address",
                                     cluster.address)) == 0
    assert time.monotonic() - began < 90


def test_without_an_address_a_local_ray_instance_of_jobs_cpus_runs_the_campaign(campaigns, short_scenario, tmp_path):
    local, _ = campaigns
    out = tmp_path / "bags"
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}  # as a user's shell: nothing set
    env["PYTHONPATH"] = os.pathsep.join([p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p] + [SRC])
    command = [sys.executable, os.path.join(REPO, "scripts", "run_experiments")] + campaign_args(
        short_scenario, out, 3, SEED, "--backend", "ray", "--jobs", "2")
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    assert "3 runs, 0 success, 0 collision, 3 timeout, 0 failed" in done.stdout
    assert "Traceback" not in done.stderr and "INFO" not in done.stderr, done.stderr
    for i in range(3):
        assert read_bytes(bag(out, i)) == read_bytes(bag(local, i))


def test_bad_backend_options_exit_2_with_one_line(short_scenario, tmp_path, capsys):
    for extra, expected in ((["--address", "auto"], "--address: only with --backend ray"),
                            (["--shared-out"], "--shared-out: only with --backend ray")):
        assert runner.main(campaign_args(short_scenario, tmp_path / "bags", 1, SEED, *extra)) == 2
        err = capsys.readouterr().err
        assert err.strip().splitlines() == ["run_experiments: error: %s" % expected], err
    assert not os.path.exists(str(tmp_path / "bags"))


def test_without_ray_the_backend_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(BackendError, match=r"pip install ray==2\.61\.0"):
        RayBackend(address="127.0.0.1:1").start()


def test_local_backend_retries_a_run_that_raises_once(short_scenario, tmp_path, monkeypatch, capsys):
    real, failed = runner.run_episode, []

    def flaky(scenario, planner_config, seed, bag_path, **kwargs):
        if kwargs["index"] == 1 and not failed:
            failed.append(1)
            open(bag_path + ".active", "w").close()  # a partial bag
            raise RuntimeError("simulated failure of the first attempt")
        return real(scenario, planner_config, seed, bag_path, **kwargs)

    monkeypatch.setattr(runner, "run_episode", flaky)
    out = tmp_path / "bags"
    assert runner.main(campaign_args(short_scenario, out, 2, SEED)) == 0
    assert sorted(os.listdir(str(out))) == sorted([os.path.basename(bag(out, 0)), os.path.basename(bag(out, 1)),
                                                   OUTCOMES, "failures.log"])  # no stale .bag.failed
    assert "simulated failure of the first attempt (attempt 1 of 2, tried again)" in (out / "failures.log").read_text()
    assert "2 runs, 0 success, 0 collision, 2 timeout, 0 failed" in capsys.readouterr().out
