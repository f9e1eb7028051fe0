"""Smoke test of benchmark_simulation's output (figures are printed, never asserted)."""

from __future__ import annotations

import json

from dra_mppi_ros.bench import simulation as benchmark


def test_benchmark_prints_one_json_line_per_crowd_size_and_model(capsys, monkeypatch):
    monkeypatch.setattr(benchmark, "time_crowd_step", lambda count, model, steps=2000: 1e-4)
    benchmark.main(["--runs", "0"])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["model"], r["pedestrians"]) for r in rows] == [
        (m, n) for m in ("unimodal", "multimodal") for n in (4, 8, 12)
    ]
    assert all(r["benchmark"] == "crowd_step" and r["ms"] == 0.1 for r in rows)
    assert benchmark.time_crowd_step(3, "unimodal", steps=5) > 0.0
