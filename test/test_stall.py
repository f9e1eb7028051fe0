"""Stall relief (cost.stall_time): a robot that has not progressed for stall_time seconds scales the risk beyond
the strict steps by stall_risk_factor; the strict steps keep their constraint. Off by default."""

from __future__ import annotations

import torch
from planner_scenes import corridor_planner

from dra_mppi_ros.planning.config import COST_SCHEMA
from dra_mppi_ros.planning.critics import risk_profile_cost


def test_off_by_default():
    assert COST_SCHEMA.defaults()["stall_time"] is None
    planner = corridor_planner()
    for i in range(30):
        planner.plan([0.0, 0.0, 0.0, 0.0, 0.0], None, now=0.2 * i)
    assert not planner.stalled


def test_tail_scale_scales_only_the_steps_beyond_the_strict_ones():
    w = dict(COST_SCHEMA.defaults(), risk_strict_steps=5, risk_discount=1.0, risk_soft=10.0, risk_excess=0.0,
             risk_hard=1000.0)
    cp = torch.zeros(2, 20)
    cp[0, 2] = 0.01   # strict part, under sigma
    cp[1, 12] = 0.2   # tail, over sigma (tail_hard 0)
    plain, over = risk_profile_cost(cp, 0.05, w)
    scaled, over_scaled = risk_profile_cost(cp, 0.05, w, tail_scale=0.25)
    assert torch.allclose(plain, torch.tensor([0.1, 2.0]))
    assert torch.allclose(scaled, torch.tensor([0.1, 0.5]))
    assert torch.equal(over, over_scaled)


def test_stalled_after_the_window_without_progress_and_not_while_moving():
    planner = corridor_planner(cost={"stall_time": 2.0, "stall_progress": 0.25})
    flags = []
    for i in range(16):  # standing still at x = 1: stalled once 2 s of history show no progress
        planner.plan([1.0, 0.0, 0.0, 0.0, 0.0], None, now=0.2 * i)
        flags.append(planner.stalled)
    assert flags[:10] == [False] * 10 and all(flags[10:])
    reason = planner.plan([1.0, 0.0, 0.0, 0.0, 0.0], None, now=0.2 * 16).diagnostics.reason
    assert reason.endswith("; stalled (under 25 % of v_ref for 2.0 s): risk beyond step 5 x 0.25"), reason
    for i in range(17, 40):  # moving at v_ref (2 m/s): never stalled once the window holds the motion
        planner.plan([1.0 + 2.0 * 0.2 * (i - 16), 0.0, 0.0, 2.0, 0.0], None, now=0.2 * i)
    assert not planner.stalled
    planner.plan([12.0, 0.0, 0.0, 0.0, 0.0], None, now=1.0)  # the clock went back: history cleared
    assert not planner.stalled
    planner.reset()
    assert planner._progress == [] and not planner.stalled



def test_no_stall_in_the_paper_form():
    """risk_strict_steps null (config/planner_paper.yaml): no tail to relax, so never stalled."""
    planner = corridor_planner(cost={"stall_time": 1.0, "risk_strict_steps": None})
    for i in range(20):
        planner.plan([1.0, 0.0, 0.0, 0.0, 0.0], None, now=0.2 * i)
    assert not planner.stalled
