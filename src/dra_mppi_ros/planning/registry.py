"""The planner registry: every planner is one factory registered by name; MPPI variants are critic lists.

A planner implements :class:`dra_mppi_ros.planning.protocol.Planner` (``plan(state, prediction, now) ->
PlanResult`` and a few attributes); :func:`register_planner` makes it selectable as ``planner: NAME`` in
``config/planner*.yaml``, by ``run_experiments --planner NAME``, ``sim.launch planner:=NAME`` and
``robot.launch planner:=NAME`` — runner, nodes, launch files and scorer need no change to gain one::

    register_planner("my_planner", MyPlanner)   # MyPlanner(config) -> a Planner

DRA-MPPI and vanilla MPPI are one MPPI core (:class:`~dra_mppi_ros.planning.planner.MppiPlanner`) with
two critic lists (:data:`MPPI_VARIANTS`). Risk estimators come from :mod:`dra_mppi_ros.risk`, built with
the options their class declares (:func:`dra_mppi_ros.risk.estimator_options`).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from dra_mppi_ros.configuration import ConfigError, load_yaml
from dra_mppi_ros.planning.config import merge_config, validate_planner_config
from dra_mppi_ros.planning.critics import (
    Critic,
    OverspeedCritic,
    ProximityCritic,
    RiskCritic,
    RotationCritic,
    SpeedCritic,
    TrackingCritic,
    WallsCritic,
)
from dra_mppi_ros.planning.planner import MppiPlanner
from dra_mppi_ros.types import MixturePrediction

#: The critic lists of the MPPI variants, summed in this order.
MPPI_VARIANTS: Dict[str, Tuple[str, ...]] = {
    "dra_mppi": ("tracking", "speed", "rotation", "overspeed", "walls", "risk"),
    "vanilla_mppi": ("tracking", "speed", "rotation", "overspeed", "walls", "proximity"),
}


def risk_aware(critic_names: Sequence[str]) -> bool:
    """Whether an MPPI variant with these critics is risk-aware (it has the risk critic): it runs a risk estimator,
    may condition its forecasts on its plan (``agents.reaction``), hold their covariances in its risk
    (``agents.covariance_hold_step``), discounts its speed term like its risk (``cost.speed_discount``) and states
    that term's weight at ``cost.speed_reference``; vanilla MPPI, without it, stays the paper's baseline."""
    return "risk" in critic_names


#: ``name -> factory(config) -> Planner``.
PLANNERS: Dict[str, Callable[[Mapping[str, Any]], Any]] = {}


def register_planner(name: str, factory: Callable[[Mapping[str, Any]], Any]) -> None:
    """Make ``factory(validated config) -> Planner`` selectable as ``planner: name``."""
    if name in PLANNERS:
        raise ValueError("planner %r is registered already" % name)
    PLANNERS[name] = factory


def planner_names() -> Tuple[str, ...]:
    return tuple(PLANNERS)


def _estimator(method: str, cfg: Mapping[str, Any], device: torch.device, dtype: torch.dtype):
    from dra_mppi_ros import risk

    if method not in risk.METHODS:
        raise ConfigError("estimator: %r is not one of %s" % (method, ", ".join(repr(m) for m in risk.METHODS)))
    offered = {"n_mc": cfg["n_mc"], "seed": cfg["seed"]}
    options = {k: v for k, v in offered.items() if k in risk.estimator_options(method)}
    return risk.make_estimator(method, device=device, dtype=dtype, **options)


def estimator_names(cfg: Mapping[str, Any]) -> Tuple[str, str]:
    """``(estimator, plan_estimator)`` a DRA-MPPI planner built from ``cfg`` runs (nulls resolved)."""
    from dra_mppi_ros import risk

    method = risk.DEFAULT_METHOD if cfg["estimator"] is None else cfg["estimator"]
    plan = method if cfg["plan_estimator"] is None else cfg["plan_estimator"]
    for key, name in (("estimator", method), ("plan_estimator", plan)):
        if name not in risk.METHODS:
            raise ConfigError("%s: %r is not one of %s" % (key, name, ", ".join(repr(m) for m in risk.METHODS)))
    return method, plan


class MppiCritics:
    """The critic factory of one MPPI variant: builds its critic list from a config (see ``CriticFactory``)."""

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)

    def __call__(self, cfg: Mapping[str, Any], device: torch.device, dtype: torch.dtype,
                 previous: Optional[Sequence[Critic]] = None) -> Tuple[List[Critic], str, str]:
        method = plan_method = ""
        critics: List[Critic] = []
        for name in self.names:
            if name == "risk":
                method, plan_method = estimator_names(cfg)
                old = next((c for c in previous or () if isinstance(c, RiskCritic)), None)
                keep = old is not None and old.method == method
                estimator = old.estimator if keep else _estimator(method, cfg, device, dtype)
                plan_keep = old is not None and old.plan_method == plan_method
                if plan_method == method:
                    # One instance for both: its input cache then serves the plan's call from the samples' one
                    # (the estimators are deterministic functions of their inputs, so results are unchanged).
                    plan_estimator = estimator
                elif plan_keep and old.plan_estimator is not old.estimator:
                    plan_estimator = old.plan_estimator
                else:
                    plan_estimator = _estimator(plan_method, cfg, device, dtype)
                critic: Critic = RiskCritic(estimator, plan_estimator, method, plan_method)
            elif name == "proximity":
                critic = ProximityCritic(cfg["agents"]["vanilla_prediction"])
            elif name == "speed":
                critic = SpeedCritic(risk_aware=risk_aware(self.names))
            else:
                critic = _SIMPLE_CRITICS[name]()
            critics.append(critic)
        return critics, method, plan_method


_SIMPLE_CRITICS = {c.name: c for c in (TrackingCritic, RotationCritic, OverspeedCritic, WallsCritic)}


def _mppi(variant: str) -> Callable[[Mapping[str, Any]], MppiPlanner]:
    critics = MppiCritics(MPPI_VARIANTS[variant])
    aware = risk_aware(MPPI_VARIANTS[variant])
    return lambda cfg: MppiPlanner(cfg, variant, critics, risk_aware=aware)


register_planner("dra_mppi", _mppi("dra_mppi"))
register_planner("vanilla_mppi", _mppi("vanilla_mppi"))


def _sh_mpc(cfg: Mapping[str, Any]):
    from dra_mppi_ros.planning.sh_mpc import ShMpcPlanner  # imports CasADi only when selected

    return ShMpcPlanner(cfg)


register_planner("sh_mpc", _sh_mpc)

#: ``name -> (config -> estimator name)`` for the planners outside :data:`MPPI_VARIANTS` that run a risk
#: estimator (the others run none: "").
PLANNER_ESTIMATORS: Dict[str, Callable[[Mapping[str, Any]], str]] = {}


def _frenet(cfg: Mapping[str, Any]):
    from dra_mppi_ros.planning.frenet import FrenetPlanner

    return FrenetPlanner(cfg)


register_planner("frenet", _frenet)
PLANNER_ESTIMATORS["frenet"] = lambda cfg: estimator_names(cfg)[0]


def estimator_name_for(config: Mapping[str, Any]) -> str:
    """The risk estimator a planner built from the validated ``config`` runs ("" when it runs none)."""
    if config["planner"] in PLANNER_ESTIMATORS:
        return PLANNER_ESTIMATORS[config["planner"]](config)
    if not risk_aware(MPPI_VARIANTS.get(config["planner"], ())):
        return ""
    return estimator_names(config)[0]


def make_planner(config: Optional[Mapping[str, Any]] = None):
    """The planner named by ``config['planner']``, warmed up (:func:`warm_up`: first-call costs are paid here,
    not in the first control period)."""
    cfg = validate_planner_config(config)
    planner = PLANNERS[cfg["planner"]](cfg)
    warm_up(planner)
    return planner


def planner_from_yaml(path: Union[str, os.PathLike], overrides: Optional[Mapping[str, Any]] = None):
    """:func:`make_planner` from a YAML file (plus ``overrides`` merged in); errors name the file."""
    data = merge_config(load_yaml(path), overrides)
    try:
        validate_planner_config(data)
    except ConfigError as exc:
        raise ConfigError("%s: %s" % (os.fspath(path), exc)) from None
    return make_planner(data)


def warm_up(planner: Any) -> None:
    """One planning step on a synthetic scene (isotropic, anisotropic and multi-modal agents) so that lazy
    allocations and first-call costs are paid now; then the planner is reset (state as constructed)."""
    path = planner.path
    steps = planner.horizon
    t = planner.dt * np.arange(1, steps + 1)
    means = np.zeros((2, 2, steps, 2))
    means[:, :, :, 0] = np.array([3.0, 4.0])[:, None, None] - 0.5 * t
    means[1, 1, :, 1] = 0.3 * t
    covs = np.broadcast_to(np.diag([0.04, 0.04]), (2, 2, steps, 2, 2)).copy()
    covs[1] = np.array([[0.09, 0.02], [0.02, 0.04]])
    prediction = MixturePrediction([0, 1], [0.3, 0.3], means, covs, [[1.0, 0.0], [0.7, 0.3]], planner.dt)
    try:
        planner.set_reference_path([[0.0, 0.0], [10.0, 0.0], [20.0, 1.0]])
        planner.plan([0.0, 0.0, 0.0, 1.0, 0.0], prediction, 0.0)
    finally:
        planner.path = path
        planner.reset()
