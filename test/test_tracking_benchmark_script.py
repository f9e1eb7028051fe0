"""benchmark_perception runs and prints one JSON record per benchmark (figures are not asserted)."""

from __future__ import annotations

import json

from dra_mppi_ros.bench import perception as benchmark_perception


def test_benchmark_prints_json_lines_for_tracker_and_predictors(capsys):
    benchmark_perception.main(["--repeats", "3"])
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["benchmark"] for r in records] == [
        "tracker_update_labelled", "tracker_update_unlabelled", "predict_constant_velocity", "predict_markov_chain",
    ]
    assert records[0]["confirmed_tracks"] == 20 and records[1]["confirmed_tracks"] == 20
    assert (records[3]["agents"], records[3]["modes"], records[3]["steps"]) == (12, 4, 20)
    assert all(r["calls"] == 3 and r["median_ms"] > 0 for r in records)
