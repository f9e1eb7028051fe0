"""The risk's time profile (cost.risk_strict_steps, risk_tail_hard, risk_discount): the paper's form by default."""

from __future__ import annotations

import torch

from dra_mppi_ros.configuration import config_path, load_yaml
from dra_mppi_ros.planning.config import COST_SCHEMA, merge_config
from dra_mppi_ros.planning.costs import risk_cost
from dra_mppi_ros.planning.critics import risk_profile_cost


def weights(**changes):
    """The paper configuration's cost weights (config/planner_paper.yaml) with ``changes``."""
    w = COST_SCHEMA.validate(load_yaml(config_path("planner_paper.yaml"))["cost"])
    w.update(changes)
    return w


def test_shipped_defaults_are_the_risk_budget():
    shipped = COST_SCHEMA.defaults()
    assert (shipped["risk_strict_steps"], shipped["risk_discount"], shipped["risk_speed"], shipped["risk_soft"]) == (
        5, 0.85, 200.0, 200.0)
    paper = weights()
    assert (paper["risk_strict_steps"], paper["risk_discount"], paper["risk_speed"]) == (None, 1.0, 0.0)


def test_defaults_are_the_paper_form():
    cp = torch.rand(50, 20, generator=torch.Generator().manual_seed(0)) * 0.1
    cost, violates = risk_profile_cost(cp, 0.05, weights())
    assert torch.equal(cost, risk_cost(cp, 0.05, 200.0, 1000.0))
    assert torch.equal(violates, cp.amax(dim=1) > 0.05)


def test_strict_steps_make_only_the_first_steps_a_constraint():
    cp = torch.zeros(3, 10)
    cp[0, 1] = 0.2   # over sigma inside the strict part
    cp[1, 6] = 0.2   # over sigma beyond it
    cost, violates = risk_profile_cost(cp, 0.05, weights(risk_strict_steps=4, risk_tail_hard=50.0, risk_soft=10.0))
    assert violates.tolist() == [True, False, False]
    assert torch.allclose(cost, torch.tensor([10 * 0.2 + 1000.0, 10 * 0.2 + 50.0, 0.0]))
    _, none = risk_profile_cost(cp, 0.05, weights(risk_strict_steps=0))
    assert not none.any()


def test_discount_weighs_later_steps_less():
    cp = torch.zeros(2, 5)
    cp[0, 0] = 0.01
    cp[1, 4] = 0.01
    cost, _ = risk_profile_cost(cp, 0.05, weights(risk_discount=0.5, risk_soft=100.0))
    assert torch.allclose(cost, torch.tensor([1.0, 0.0625]))


def test_risk_speed_charges_speed_where_collisions_are_likely():
    from dra_mppi_ros.planning.critics import risk_speed_cost

    cp = torch.tensor([[0.1, 0.1, 0.0, 0.5]])
    speed = torch.tensor([[2.0, 1.0, 2.0, 2.0]])
    assert torch.allclose(risk_speed_cost(cp, speed, weights()), torch.tensor([0.3 + 1.0]))
    assert torch.allclose(risk_speed_cost(cp, speed, weights(risk_strict_steps=2)), torch.tensor([0.3]))
    assert weights()["risk_speed"] == 0.0  # the paper's critic has no such term


def test_risk_excess_prefers_the_least_likely_collision_when_boxed_in():
    """Both rollouts exceed sigma: the count alone prefers two steps at CP 0.9 to three at 0.06; with the excess
    term the one less likely to collide costs less. Under sigma it costs nothing; the paper has none."""
    cp = torch.zeros(3, 6)
    cp[0, 1:3] = 0.9    # brief, near-certain collision
    cp[1, 1:4] = 0.06   # longer, slight excess
    cp[2, 1:4] = 0.04   # under sigma
    counted, violates = risk_profile_cost(cp, 0.05, weights(risk_strict_steps=5, risk_soft=0.0))
    assert counted[0] < counted[1] and violates.tolist() == [True, True, False]
    sized, again = risk_profile_cost(cp, 0.05, weights(risk_strict_steps=5, risk_soft=0.0, risk_excess=20000.0))
    assert sized[1] < sized[0] and torch.equal(again, violates)
    assert torch.allclose(sized - counted, torch.tensor([20000 * 2 * 0.85, 20000 * 3 * 0.01, 0.0]))
    beyond = torch.zeros(1, 6)
    beyond[0, 5] = 0.9  # beyond the strict steps: no excess
    assert torch.equal(risk_profile_cost(beyond, 0.05, weights(risk_strict_steps=5, risk_excess=1e4))[0],
                       risk_profile_cost(beyond, 0.05, weights(risk_strict_steps=5))[0])
    assert weights()["risk_excess"] == 0.0


def test_speed_discount_moves_the_speed_weight_to_the_first_steps():
    from dra_mppi_ros.planning.costs import speed_cost

    assert COST_SCHEMA.defaults()["speed_discount"] == 1.0 and weights()["speed_discount"] == 1.0  # off
    steps = 20
    flat = torch.full((1, steps), 1.5)
    # a constant shortfall costs the same with any discount: the profile is normalised to T
    for discount in (1.0, 0.85, 0.5):
        assert torch.allclose(speed_cost(flat, 2.0, 2.0, discount), torch.tensor([2.0 * 0.5 * steps]))
    # the same speeds in either order: waiting first and hurrying later costs more once discounted
    ramp = torch.linspace(0.0, 2.0, steps)
    wait_then_go, go_then_wait = ramp.unsqueeze(0), ramp.flip(0).unsqueeze(0)
    assert torch.allclose(speed_cost(wait_then_go, 2.0, 2.0), speed_cost(go_then_wait, 2.0, 2.0))
    assert float(speed_cost(wait_then_go, 2.0, 2.0, 0.85)) > 1.5 * float(speed_cost(go_then_wait, 2.0, 2.0, 0.85))
    # discount 0: only the first step counts, with the whole weight
    first_only = speed_cost(wait_then_go, 2.0, 2.0, 0.0)
    assert torch.allclose(first_only, torch.tensor([2.0 * steps * 2.0]))


def test_speed_discount_is_for_the_risk_aware_variant_only():
    from dra_mppi_ros.planning.registry import make_planner

    cfg = merge_config(load_yaml(config_path("planner.yaml")), {"cost": {"speed_discount": 0.85}})
    dra = make_planner(dict(cfg, planner="dra_mppi", num_samples=32, device="cpu"))
    vanilla = make_planner(dict(cfg, planner="vanilla_mppi", num_samples=32, device="cpu"))
    speed = {p.name: next(c for c in p.critics if c.name == "speed") for p in (dra, vanilla)}
    assert speed["dra_mppi"].risk_aware and not speed["vanilla_mppi"].risk_aware


def _speed_costs(v_ref, speeds, speed_reference):
    """The speed critic's cost of DRA-MPPI and of vanilla MPPI on straight rollouts at ``speeds`` (one per
    rollout, constant over T = 10 steps) along a 100 m path, at ``v_ref``."""
    from dra_mppi_ros.dynamics import Trajectories
    from dra_mppi_ros.planning.critics import CriticContext
    from dra_mppi_ros.planning.reference import ReferencePath
    from dra_mppi_ros.planning.registry import make_planner

    cfg = merge_config(load_yaml(config_path("planner.yaml")),
                       {"cost": {"v_ref": v_ref, "speed_reference": speed_reference}})
    steps, dt = 10, 0.2
    v = torch.tensor(speeds, dtype=torch.float32).unsqueeze(1).repeat(1, steps + 1)
    x = torch.cumsum(torch.cat([torch.zeros(len(speeds), 1), v[:, 1:] * dt], dim=1), dim=1)
    traj = Trajectories(x, torch.zeros_like(x), torch.zeros_like(x), v, torch.zeros_like(x))
    out = {}
    for name in ("dra_mppi", "vanilla_mppi"):
        planner = make_planner(dict(cfg, planner=name, num_samples=32, device="cpu"))
        critic = next(c for c in planner.critics if c.name == "speed")
        ctx = CriticContext(ReferencePath([[0.0, 0.0], [100.0, 0.0]]), 0.0, None, planner.weights, 2.5, None,
                            None, 0.05, steps, dt)
        out[name] = critic(traj, ctx).cost
    return out


def test_speed_reference_prices_waiting_as_a_fraction_of_v_ref():
    from dra_mppi_ros.planning.costs import speed_scale

    assert COST_SCHEMA.defaults()["speed_reference"] == 2.0 and weights()["speed_reference"] is None
    assert speed_scale({"speed_reference": 2.0, "v_ref": 1.0}) == 2.0
    assert speed_scale({"speed_reference": None, "v_ref": 1.0}) == 1.0
    assert speed_scale({"speed_reference": 2.0, "v_ref": 0.0}) == 1.0  # no reference speed: nothing to scale by
    stand_and_half = [0.0, 0.5]  # standing still, and half the reference speed (at v_ref 1)
    slow = _speed_costs(1.0, stand_and_half, 2.0)
    fast = _speed_costs(2.0, [0.0, 1.0], 2.0)  # the same fractions of v_ref 2
    # DRA-MPPI: standing still (or at half of v_ref) costs the same at v_ref 1 as at v_ref 2
    assert torch.allclose(slow["dra_mppi"], fast["dra_mppi"])
    assert torch.allclose(fast["dra_mppi"], torch.tensor([2.0 * 2.0 * 10, 2.0 * 1.0 * 10]))
    # unscaled (null; vanilla MPPI always): at v_ref 1 standing still costs half as much
    unscaled = _speed_costs(1.0, stand_and_half, None)
    assert torch.allclose(unscaled["dra_mppi"], 0.5 * fast["dra_mppi"])
    assert torch.allclose(slow["vanilla_mppi"], unscaled["dra_mppi"])
    assert torch.allclose(fast["vanilla_mppi"], fast["dra_mppi"])  # at v_ref 2 = speed_reference: no change
