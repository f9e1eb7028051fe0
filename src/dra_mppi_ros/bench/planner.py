"""Planner step timing: ``scripts/benchmark_planner`` prints one JSON object per configuration and line.

Fields: ``planner, estimator, plan_estimator, agents, modes, covariance, K, T, n_mc, device, threads,
steps, median_ms, p90_ms, p99_ms, max_ms, mean_ms``, the pruning counts and, with ``--phases``, the
mean time per step of each phase. Each configuration times the full ``plan`` step (prediction
handling, sampling, rollout, costs, risk, weights, plan evaluation) after ``--warmup`` untimed steps.

Scenes. By default the paper-sized crowds of the first benchmark (4, 8, 12 pedestrians unimodal and
8 x 4 modes, a random crowd 1.5-12 m ahead of the robot, isotropic). ``--table`` gives the scale rows
(12 / 24 / 48 / 96 pedestrians x 1 / 4 modes x K = 400 / 1000 / 2000, isotropic and anisotropic
modes): a crowd around and ahead of the robot (x from -4 m to +14 m of it, a 6 m corridor) walking
both ways at 0.8-1.6 m/s and moving on every step (wrapping round the region), so that the scene --
and the cost of a step -- changes like in a real crowd. Predictions are constant velocity per mode
(4 modes: straight 0.55, 30 deg left / right 0.15 each, half speed 0.15); ``iso`` covariances are
(0.05^2 + t (0.3 dt)^2) I, ``aniso`` ones have along-track variance 0.05^2 + 2 t (0.4 dt)^2 and
cross-track 0.05^2 + t (0.3 dt)^2 / 2, rotated to the mode's heading. The robot is held at the origin
(only its speed and turn rate follow the commands), heading along the corridor.

Pruning counts (means per step): ``agents_used`` (agents the planner kept after its relevance
margin), and for the ``exact`` estimator ``entries`` (K T Q rollout x step x mode entries),
``entries_evaluated`` (those the culling kept, :mod:`dra_mppi_ros.risk.exact`) and ``surviving_pct``.

Phases (``--phases``; the planner itself is not changed, the benchmark wraps its parts, each a few
microseconds of overhead): ``sampling`` (noise and control sequences), ``rollout`` (dynamics of the
samples and of the plan), ``risk`` (the safety critic: the risk estimator, or vanilla's proximity),
``critics`` (the other cost terms), ``update`` (importance weights and the temperature) and ``other``
(the rest: prediction checks and alignment, the weighted average, top samples, diagnostics). Planners that are
not MPPI (any name of ``planning.registry.planner_names()``) are timed whole.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from dra_mppi_ros.planning.config import merge_config
from dra_mppi_ros.planning.registry import make_planner, planner_names
from dra_mppi_ros.types import MixturePrediction

SCENES = ((4, 1), (8, 1), (12, 1), (8, 4))
#: The scale rows of ``--table``: agents, modes, K.
TABLE_AGENTS = (12, 24, 48, 96)
TABLE_MODES = (1, 4)
TABLE_SAMPLES = (400, 1000, 2000)
#: Region of the moving crowd relative to the robot: x range and corridor half-width [m].
CROWD_X = (-4.0, 14.0)
CROWD_HALF_WIDTH = 2.7
#: Modes of the moving crowd: (heading change [rad], speed factor, weight).
CROWD_MODES = ((0.0, 1.0, 0.55), (np.pi / 6, 1.0, 0.15), (-np.pi / 6, 1.0, 0.15), (0.0, 0.5, 0.15))
PHASES = ("sampling", "rollout", "risk", "critics", "update", "other")


def crowd_prediction(rng: np.random.Generator, agents: int, modes: int, robot_x: float, now: float, horizon: int,
                     dt: float, noise: float = 0.3) -> MixturePrediction:
    """Random corridor crowd ahead of the robot: means [agents, modes, T, 2] (the default scenes)."""
    x = robot_x + rng.uniform(1.5, 12.0, agents)
    y = rng.uniform(-2.5, 2.5, agents)
    vx = rng.choice([-1.0, 1.0], agents) * rng.uniform(0.8, 1.6, agents)
    t = dt * np.arange(1, horizon + 1)
    means = np.empty((agents, modes, horizon, 2))
    weights = np.empty((agents, modes))
    for m in range(modes):
        switch = horizon if m == 0 else int(round(horizon * (modes - m) / modes))
        straight = np.minimum(t, switch * dt)
        diagonal = np.maximum(t - switch * dt, 0.0)
        means[:, m, :, 0] = x[:, None] + vx[:, None] * (straight + diagonal / np.sqrt(2.0))
        means[:, m, :, 1] = y[:, None] + np.abs(vx)[:, None] * diagonal / np.sqrt(2.0)
        weights[:, m] = 1.0 if modes == 1 else (0.9 if m == 0 else 0.1 / (modes - 1))
    var = 0.05**2 + (noise * dt) ** 2 * np.arange(1, horizon + 1)
    cov = np.broadcast_to(var[None, None, :, None, None] * np.eye(2), (agents, modes, horizon, 2, 2)).copy()
    return MixturePrediction(np.arange(agents), np.full(agents, 0.3), means, cov, weights, dt, stamp=now)


class MovingCrowd:
    """A crowd around and ahead of the robot that walks on every step (see the module docstring)."""

    def __init__(self, rng: np.random.Generator, agents: int, modes: int, anisotropic: bool) -> None:
        self.x = rng.uniform(CROWD_X[0], CROWD_X[1], agents)
        self.y = rng.uniform(-CROWD_HALF_WIDTH, CROWD_HALF_WIDTH, agents)
        speed = rng.uniform(0.8, 1.6, agents)
        heading = np.where(rng.random(agents) < 0.5, 0.0, np.pi) + rng.uniform(-0.3, 0.3, agents)
        self.vx, self.vy = speed * np.cos(heading), speed * np.sin(heading)
        self.modes, self.anisotropic = modes, anisotropic

    def advance(self, dt: float) -> None:
        span = CROWD_X[1] - CROWD_X[0]
        self.x = CROWD_X[0] + np.mod(self.x + self.vx * dt - CROWD_X[0], span)
        self.y = self.y + self.vy * dt
        bounce = np.abs(self.y) > CROWD_HALF_WIDTH
        self.vy = np.where(bounce, -self.vy, self.vy)
        self.y = np.clip(self.y, -CROWD_HALF_WIDTH, CROWD_HALF_WIDTH)

    def prediction(self, now: float, horizon: int, dt: float) -> MixturePrediction:
        n, m = self.x.size, self.modes
        steps = np.arange(1, horizon + 1)
        t = dt * steps
        means = np.empty((n, m, horizon, 2))
        covs = np.empty((n, m, horizon, 2, 2))
        weights = np.empty((n, m))
        speed = np.hypot(self.vx, self.vy)
        heading = np.arctan2(self.vy, self.vx)
        table = CROWD_MODES[:1] if m == 1 else CROWD_MODES[:m]
        for j, (turn, factor, weight) in enumerate(table):
            h = heading + turn
            means[:, j, :, 0] = self.x[:, None] + (factor * speed * np.cos(h))[:, None] * t
            means[:, j, :, 1] = self.y[:, None] + (factor * speed * np.sin(h))[:, None] * t
            weights[:, j] = 1.0 if m == 1 else weight
            if self.anisotropic:
                along = 0.05**2 + 2.0 * (0.4 * dt) ** 2 * steps
                cross = 0.05**2 + 0.5 * (0.3 * dt) ** 2 * steps
                c, s = np.cos(h)[:, None], np.sin(h)[:, None]
                covs[:, j, :, 0, 0] = c * c * along + s * s * cross
                covs[:, j, :, 1, 1] = s * s * along + c * c * cross
                covs[:, j, :, 0, 1] = covs[:, j, :, 1, 0] = c * s * (along - cross)
            else:
                var = 0.05**2 + (0.3 * dt) ** 2 * steps
                covs[:, j] = var[None, :, None, None] * np.eye(2)
        weights /= weights.sum(axis=1, keepdims=True)
        return MixturePrediction(np.arange(n), np.full(n, 0.3), means, covs, weights, dt, stamp=now)


class _Timed:
    """Wraps a callable, adding its wall time to ``sink[phase]`` (CUDA synchronised when asked)."""

    def __init__(self, target: Callable[..., Any], phase: str, sink: Dict[str, float], sync: bool) -> None:
        self._target, self._phase, self._sink, self._sync = target, phase, sink, sync

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        begin = time.perf_counter()
        out = self._target(*args, **kwargs)
        if self._sync:
            torch.cuda.synchronize()
        self._sink[self._phase] += time.perf_counter() - begin
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._target, name)


def instrument_phases(planner: Any, sink: Dict[str, float]) -> bool:
    """Wrap an MPPI planner's parts so that each call adds its time to ``sink``; False if not an MPPI planner."""
    from dra_mppi_ros.planning import planner as core

    if not isinstance(planner, core.MppiPlanner):
        return False
    sync = planner.device.type == "cuda"
    planner._sample_controls = _Timed(planner._sample_controls, "sampling", sink, sync)
    planner.model.rollout_components = _Timed(planner.model.rollout_components, "rollout", sink, sync)
    planner.temperature.weights = _Timed(planner.temperature.weights, "update", sink, sync)

    def wrap(critic: Any) -> Any:
        return _Timed(critic, "risk" if critic.safety else "critics", sink, sync)

    planner.critics = [wrap(c) for c in planner.critics]
    planner.plan_critics = [wrap(c) for c in planner.plan_critics]
    return True


def _estimator_of(planner: Any) -> Optional[Any]:
    for critic in getattr(planner, "critics", ()):
        critic = getattr(critic, "_target", critic)
        if getattr(critic, "name", "") == "risk":
            return getattr(critic, "estimator", None)
    return None


def _uncull(planner: Any) -> None:
    """Every exact estimator of ``planner`` (samples' and plan's) evaluates every entry on the torch path."""
    from dra_mppi_ros.risk.exact import ExactEstimator

    seen = [_estimator_of(planner), getattr(planner, "plan_estimator", None)]
    for critic in list(getattr(planner, "critics", ())) + list(getattr(planner, "plan_critics", ())):
        seen.append(getattr(getattr(critic, "_target", critic), "estimator", None))
    for estimator in seen:
        if isinstance(estimator, ExactEstimator):
            estimator.cull = False


def _percentiles(times: Sequence[float]) -> Dict[str, float]:
    arr = np.asarray(times, dtype=float)
    return {
        "median_ms": round(float(np.median(arr)), 3),
        "p90_ms": round(float(np.percentile(arr, 90)), 3),
        "p99_ms": round(float(np.percentile(arr, 99)), 3),
        "max_ms": round(float(arr.max()), 3),
        "mean_ms": round(float(arr.mean()), 3),
    }


def time_planner(config: Dict, agents: int, modes: int, repeats: int, warmup: int, seed: int = 0,
                 scene: str = "ahead", covariance: str = "iso", phases: bool = False, cull: bool = True) -> Dict:
    """Percentiles [ms] of ``repeats`` ``plan`` steps; ``scene`` is ``ahead`` (fixed random crowd ahead) or
    ``crowd`` (the moving crowd around and ahead, ``covariance`` ``iso`` or ``aniso``). ``cull=False`` runs
    the exact estimator without culling and without the compiled kernel (the dense torch path every entry
    takes, as the estimator did before culling): the reference row of a before/after comparison."""
    planner = make_planner(config)
    if not cull:
        _uncull(planner)
    rng = np.random.default_rng(seed)
    horizon, dt = planner.horizon, planner.dt
    state = np.array([0.0, 0.0, 0.0, 2.0 if scene == "ahead" else 1.0, 0.0])
    crowd = MovingCrowd(rng, agents, modes, covariance == "aniso") if scene == "crowd" else None
    fixed = None if crowd is not None else crowd_prediction(rng, agents, modes, 0.0, 0.0, horizon, dt)
    sink = {name: 0.0 for name in PHASES}
    phased = phases and instrument_phases(planner, sink)
    estimator = _estimator_of(planner)
    times: List[float] = []
    split = {name: 0.0 for name in PHASES}
    counts = {"agents_used": 0.0, "entries": 0.0, "entries_evaluated": 0.0}
    has_stats = estimator is not None and hasattr(estimator, "stats")
    sample_stats: Dict[str, int] = {}
    if has_stats:
        # The samples' call's counts (the plan's call may follow on the same estimator and overwrite ``stats``).
        inner, samples = estimator.joint_probability, int(planner.config["num_samples"])

        def recorded(inputs: Any) -> Any:
            out = inner(inputs)
            if inputs.num_rollouts == samples:
                sample_stats.clear()
                sample_stats.update(estimator.stats)
            return out

        estimator.joint_probability = recorded
    for i in range(warmup + repeats):
        now = i * dt
        if crowd is not None:
            crowd.advance(dt)
            prediction = crowd.prediction(now, horizon, dt)
        else:
            prediction = fixed
            prediction.stamp = now
        for name in sink:
            sink[name] = 0.0
        begin = time.perf_counter()
        result = planner.plan(state, prediction, now)
        if planner.device.type == "cuda":
            torch.cuda.synchronize()
        elapsed = time.perf_counter() - begin
        if i >= warmup:
            times.append(elapsed * 1e3)
            if phased:
                for name in PHASES[:-1]:
                    split[name] += sink[name]
                split["other"] += elapsed - sum(sink[name] for name in PHASES[:-1])
            diag = result.diagnostics
            counts["agents_used"] += float(getattr(diag, "num_agents", agents))
            if has_stats:
                counts["entries"] += sample_stats.get("candidates", 0)
                counts["entries_evaluated"] += sample_stats.get("evaluated", 0)
        # Hold the robot in place, moving only its heading/speed state.
        state = np.array([0.0, 0.0, 0.0, float(result.command[0]), float(result.command[1])])
    row: Dict[str, Any] = {
        "planner": planner.name,
        "estimator": getattr(planner, "estimator_name", "") or None,
        "plan_estimator": getattr(planner, "plan_method", None),
        "scene": scene,
        "agents": agents,
        "modes": modes,
        "covariance": covariance,
        "K": getattr(planner, "num_samples", None),
        "T": horizon,
        "n_mc": planner.config.get("n_mc"),
        "device": str(planner.device),
        "threads": torch.get_num_threads(),
        "steps": repeats,
        "cull": bool(cull),
    }
    row.update(_percentiles(times))
    row["agents_used"] = round(counts["agents_used"] / repeats, 1)
    if has_stats and counts["entries"]:
        row["entries"] = int(round(counts["entries"] / repeats))
        row["entries_evaluated"] = int(round(counts["entries_evaluated"] / repeats))
        row["surviving_pct"] = round(100.0 * counts["entries_evaluated"] / counts["entries"], 2)
    if phased:
        row["phases_ms"] = {name: round(1e3 * split[name] / repeats, 3) for name in PHASES}
    return row


def _scenes(text: Optional[Sequence[str]]) -> Tuple[Tuple[int, int], ...]:
    return tuple(tuple(int(v) for v in s.lower().split("x")) for s in text)  # type: ignore[misc]


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", "--steps", dest="repeats", type=int, default=None,
                        help="timed steps per configuration (default 30; 200 with --table, 60 with --quick)")
    parser.add_argument("--warmup", type=int, default=5, help="untimed steps first (default 5)")
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads, the planner's 'threads' setting (default: the planner config's, 1)")
    parser.add_argument("--device", default="auto", help="auto, cpu, cuda (default auto)")
    parser.add_argument("--planner", nargs="*", default=None,
                        help="planners to time, any of planning.registry.planner_names() (default: dra_mppi once "
                             "per estimator, then vanilla_mppi; with --table: dra_mppi)")
    parser.add_argument("--estimators", nargs="*", default=None,
                        help="risk methods for dra_mppi (default: all of dra_mppi_ros.risk.METHODS; --table: exact)")
    parser.add_argument("--no-vanilla", action="store_true", help="skip vanilla_mppi (default rows)")
    parser.add_argument("--table", action="store_true",
                        help="the scale rows: 12/24/48/96 agents x 1/4 modes x K 400/1000/2000, moving crowd")
    parser.add_argument("--quick", action="store_true",
                        help="fewer steps (60, warm-up 3) so that the whole --table fits in a few minutes")
    parser.add_argument("--scenes", nargs="*", default=None,
                        help="AGENTSxMODES, e.g. 12x1 48x4 (default: 4x1 8x1 12x1 8x4; --table: all of its rows)")
    parser.add_argument("--samples", type=int, nargs="*", default=None,
                        help="K values (default 400; --table: 400 1000 2000)")
    parser.add_argument("--covariance", nargs="*", choices=("iso", "aniso"), default=None,
                        help="covariance kinds of the moving crowd (default with --table: iso aniso)")
    parser.add_argument("--phases", action="store_true", help="add the time split by phase (phases_ms)")
    parser.add_argument("--horizon", type=int, default=20, help="T (default 20)")
    parser.add_argument("--n-mc", type=int, default=20000, help="Monte Carlo points (default 20000)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    parser.add_argument("--compare-cull", action="store_true",
                        help="time every dra_mppi exact row twice in the same run: first without culling and "
                             "without the compiled kernel (cull false: the estimator before culling), then as "
                             "shipped (cull true)")
    args = parser.parse_args(argv)
    for name in args.planner or ():
        if name not in planner_names():
            parser.error("--planner: %r is not one of %s" % (name, ", ".join(planner_names())))
    return args


def rows(args: argparse.Namespace) -> List[Tuple[Dict, int, int, str, str]]:
    """``(config, agents, modes, scene, covariance)`` for every row ``args`` ask for, in print order."""
    from dra_mppi_ros import risk

    if args.table:
        scenes = _scenes(args.scenes) if args.scenes else tuple((a, m) for m in TABLE_MODES for a in TABLE_AGENTS)
        samples = args.samples or list(TABLE_SAMPLES)
        kinds = args.covariance or ["iso", "aniso"]
        methods = list(args.estimators) if args.estimators else [risk.DEFAULT_METHOD]
        planners = list(args.planner) if args.planner else ["dra_mppi"]
        scene = "crowd"
    else:
        scenes = _scenes(args.scenes) if args.scenes else SCENES
        samples = args.samples or [400]
        kinds = args.covariance or ["iso"]
        methods = list(risk.METHODS) if args.estimators is None else list(args.estimators)
        planners = list(args.planner) if args.planner else (["dra_mppi"] + ([] if args.no_vanilla else
                                                                             ["vanilla_mppi"]))
        scene = "crowd" if args.covariance else "ahead"
    base = {
        "device": args.device,
        "horizon": args.horizon,
        "n_mc": args.n_mc,
        "reference": {"path": [[-10.0, 0.0], [100.0, 0.0]]},
        "boundary": {"y_min": -3.0, "y_max": 3.0},
    }
    if args.threads is not None:
        base["threads"] = args.threads
    out = []
    for name in planners:
        variants = [{"planner": name, "estimator": m} for m in methods] if name == "dra_mppi" else [{"planner": name}]
        for variant in variants:
            for k in samples:
                for kind in kinds:
                    for agents, modes in scenes:
                        config = merge_config(base, dict(variant, num_samples=k))
                        out.append((config, agents, modes, scene, kind))
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (60 if args.quick else 200 if args.table else 30)
    warmup = 3 if args.quick else args.warmup
    for config, agents, modes, scene, kind in rows(args):
        exact = config.get("planner") == "dra_mppi" and config.get("estimator") in (None, "exact")
        for cull in ((False, True) if args.compare_cull and exact else (True,)):
            row = time_planner(config, agents, modes, repeats, warmup, seed=args.seed, scene=scene,
                               covariance=kind, phases=args.phases, cull=cull)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
