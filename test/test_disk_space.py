"""run_experiments and sweep stop before the first run when the bags would not fit the bag folder's disk (one
line, status 2; --ignore-disk-space runs anyway); output_paths.check_bag_space says how much is needed and free.
The campaign's case is in test_evaluation_report."""

from __future__ import annotations

import collections

import pytest

from dra_mppi_ros import output_paths
from dra_mppi_ros.experiments import runner, sweep
from dra_mppi_ros.output_paths import MEGABYTES_PER_BAG, OutputPathError, check_bag_space

USAGE = collections.namedtuple("usage", "total used free")


@pytest.fixture
def free_20_mb(monkeypatch):
    monkeypatch.setattr(output_paths.shutil, "disk_usage", lambda path: USAGE(10 ** 12, 10 ** 12, 20 * 10 ** 6))


class Reached(Exception):
    pass


@pytest.fixture
def runs_started(monkeypatch):
    started = []

    def run_tasks(tasks, *args, **kwargs):
        started.append(len(tasks))
        raise Reached()
    monkeypatch.setattr(runner, "run_tasks", run_tasks)
    return started


def test_check_bag_space_names_the_amounts(free_20_mb, tmp_path):
    check_bag_space(str(tmp_path / "a" / "b"), 4)  # 18 MB fit (a missing folder: its existing ancestor's disk)
    check_bag_space(str(tmp_path), 0, 1e9)
    with pytest.raises(OutputPathError) as error:
        check_bag_space(str(tmp_path / "a"), 100, key="megabytes_per_bag")
    assert str(error.value) == (
        "--out %s: 100 runs' bags (%.1f MB each, megabytes_per_bag) need about %.1f GB, and its file system has 20 MB "
        "free (free some space, or point --out at a larger disk); --ignore-disk-space runs anyway"
        % (tmp_path / "a", MEGABYTES_PER_BAG, 100 * MEGABYTES_PER_BAG / 1000))


def test_run_experiments_stops_before_the_first_run(free_20_mb, runs_started, tmp_path, capsys):
    argv = ["--scenario", "config/scenarios/corridor_4_unimodal.yaml", "--planner", "dra_mppi", "--runs", "10",
            "--out", str(tmp_path / "bags"), "--quiet"]
    assert runner.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert not runs_started and len(err) == 1 and err[0].startswith("run_experiments: error: --out ")
    assert "10 runs' bags" in err[0] and "--ignore-disk-space" in err[0]
    with pytest.raises(Reached):
        runner.main(argv + ["--ignore-disk-space"])
    with pytest.raises(Reached):
        runner.main(argv[:5] + ["2"] + argv[6:])  # 2 runs fit
    assert runs_started == [10, 2]


def test_sweep_counts_only_the_runs_it_will_make(free_20_mb, runs_started, tmp_path, capsys):
    argv = ["--scenario", "corridor_4_unimodal", "--param", "cost.risk_soft=20,200", "--runs", "3", "--out",
            str(tmp_path / "sweep"), "--quiet", "--jobs", "1"]
    assert sweep.main(argv) == 2  # 6 runs x 4.5 MB
    err = capsys.readouterr().err
    assert not runs_started and "sweep: error: --out " in err and "6 runs' bags" in err
    with pytest.raises(Reached):
        sweep.main(argv + ["--ignore-disk-space"])
    assert runs_started == [6]
    done = tmp_path / "sweep" / "cost.risk_soft=20" / "corridor_4_unimodal"
    for i in range(3):  # one configuration's bags are there (an interrupted sweep): 3 runs to make, they fit
        (done / ("corridor_4_unimodal_dra_mppi_%03d.bag" % i)).write_bytes(b"")
    with pytest.raises(Reached):
        sweep.main(argv)
    assert runs_started == [6, 3]
