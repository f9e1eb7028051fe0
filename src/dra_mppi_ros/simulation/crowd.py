"""The simulated crowd: N pedestrians in the corridor under one of the paper's two motion models.

State (N pedestrians): ``ids`` [N] int, ``positions`` [N, 2] m, ``velocities`` [N, 2] m/s (the model's
velocity state), ``preferred_speeds`` [N] m/s, ``directions`` [N] (+1 walks +x, -1 walks -x),
``goals`` [N, 2] m, ``diagonal`` [N] bool (Markov-chain state). One :meth:`Crowd.step` advances ``dt``.

Models (paper, "Simulation Setup"), both with the paper's noise ``δ_{t+1} = δ_t + (v + w_t) dt``,
``w_t ~ N(0, s² I)``:

- ``unimodal``: ``v`` follows the social force model (:mod:`.social_force`): pedestrians walk to
  their goal, avoid each other, the walls and the robot (which acts as one more agent).
- ``multimodal``: ``v = v0 B`` with a constant preferred speed ``v0`` and ``B`` from a two-state
  Markov chain stepped every ``chain_step``: horizontal ``B = [d, 0]`` (``d`` the walking direction)
  switches with probability ``switch_probability`` per chain step to the absorbing diagonal
  ``B = [d, y_sign] / sqrt(2)``. As in the paper's equation these pedestrians feel no social
  forces: they neither avoid each other nor the robot (exactly the motion the Markov-chain
  predictor models). A diagonal walker reaching the wall clearance turns horizontal again (walls
  are not in the paper's model; someone walking into a wall follows it).

Noise: ``w_t`` is drawn every ``noise_step`` (the paper's dt, by default the planner's 0.2 s) and
held over the simulator steps within, so positions at multiples of ``noise_step`` have exactly the
paper's spread ``k noise_step² s² I``. It perturbs positions only: the velocity state (what the
social forces integrate, what ground truth publishes) is not corrupted.

Walls are hard: a centre never comes closer than ``radius`` to a wall (positions are projected
back and the outward velocity component removed); in the social force model the wall force keeps
pedestrians away long before that.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Union

import numpy as np

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.simulation.corridor import Corridor
from dra_mppi_ros.simulation.social_force import SocialForceParameters, velocity_update
from dra_mppi_ros.simulation.spawn import SpawnLayout
from dra_mppi_ros.types import AgentSnapshot, AgentState

MODELS = ("unimodal", "multimodal")


def steps_per_period(period: float, dt: float, name: str) -> int:
    """``period / dt`` as an integer >= 1; raises ConfigError when ``period`` is not a multiple of ``dt``."""
    steps = max(1, int(round(period / dt)))
    if abs(steps * dt - period) > 1e-6 * max(1.0, period) and period > dt:
        raise ConfigError("%s: %r s is not a multiple of the simulator step %r s" % (name, period, dt))
    return steps


def draw_preferred_speeds(count: int, mean: float, std: float, low: float, high: float,
                          rng: np.random.Generator) -> np.ndarray:
    """[count] speeds ~ N(mean, std²) clipped to [low, high] (pedsim draws N(1.34, 0.26²))."""
    if high < low:
        raise ConfigError("pedestrians: preferred_speed_max %r below preferred_speed_min %r" % (high, low))
    return np.clip(rng.normal(mean, std, size=count), low, high)


class Crowd:
    """Pedestrians of one run. Build with :meth:`from_scenario` (or directly, for tests).

    ``corridor`` defaults to the paper's (:class:`Corridor`), ``params`` to :data:`SIMULATOR_SCHEMA`'s
    defaults; ``noise_std`` 0 (no noise) unless given; ``layout`` (None: no arrivals) handles re-entry.
    """

    def __init__(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        goals: np.ndarray,
        preferred_speeds: np.ndarray,
        *,
        dt: float = 0.05,
        corridor: Optional[Corridor] = None,
        model: str = "unimodal",
        radius: float = 0.3,
        params: Optional[SocialForceParameters] = None,
        noise_std: float = 0.0,
        noise_step: float = 0.2,
        switch_probability: float = 0.025,
        chain_step: float = 0.2,
        diagonal_y_sign: int = 1,
        rng: Union[np.random.Generator, int, None] = None,
        ids: Optional[np.ndarray] = None,
        directions: Optional[np.ndarray] = None,
        layout: Optional[SpawnLayout] = None,
        speed_distribution: Optional[Mapping[str, float]] = None,
        frame_id: str = "odom",
    ) -> None:
        if model not in MODELS:
            raise ConfigError("pedestrians.model: %r is not one of %s" % (model, ", ".join(MODELS)))
        if dt <= 0.0:
            raise ConfigError("crowd: dt must be positive, got %r" % (dt,))
        self.positions = np.array(positions, dtype=float).reshape(-1, 2)
        n = self.positions.shape[0]
        self.velocities = np.array(velocities, dtype=float).reshape(n, 2)
        self.goals = np.array(goals, dtype=float).reshape(n, 2)
        self.preferred_speeds = np.array(preferred_speeds, dtype=float).reshape(n)
        for name, value in (("positions", self.positions), ("velocities", self.velocities),
                            ("goals", self.goals), ("preferred_speeds", self.preferred_speeds)):
            if not np.all(np.isfinite(value)):
                raise ValueError("crowd: %s must be finite" % name)
        self.ids = np.arange(n, dtype=np.int64) if ids is None else np.array(ids, dtype=np.int64).reshape(n)
        if directions is None:
            directions = np.where(self.goals[:, 0] >= self.positions[:, 0], 1.0, -1.0)
        self.directions = np.array(directions, dtype=float).reshape(n)
        self.diagonal = np.zeros(n, dtype=bool)
        self.dt = float(dt)
        self.corridor = corridor if corridor is not None else Corridor()
        self.model = model
        self.radius = float(radius)
        self.params = params if params is not None else SocialForceParameters()
        self.noise_std = float(noise_std)
        self.noise_steps = steps_per_period(noise_step, self.dt, "pedestrians.noise_step")
        self.switch_probability = float(switch_probability)
        self.chain_steps = steps_per_period(chain_step, self.dt, "pedestrians.chain_step")
        if diagonal_y_sign not in (1, -1):
            raise ConfigError("pedestrians.diagonal_y_sign: must be 1 or -1, got %r" % (diagonal_y_sign,))
        self.diagonal_y_sign = float(diagonal_y_sign)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.layout = layout
        self.speed_distribution = dict(speed_distribution or {})
        self.frame_id = frame_id
        self.noise = np.zeros((n, 2))
        self.step_index = 0
        self.time = 0.0
        self.next_id = int(self.ids.max()) + 1 if n else 0
        #: Counters since construction: chain switches, chain trials, wall contacts, arrivals.
        self.stats = {"chain_trials": 0, "chain_switches": 0, "wall_contacts": 0, "arrivals": 0}
        #: Unimodal steps through the compiled kernel (:mod:`.social_force_kernel`) when numba is there; False:
        #: the numpy functions of :mod:`.social_force` (the reference, the same model to 1e-12).
        self.compiled = True
        if model == "multimodal":
            self.velocities = self.chain_velocities()

    # ---------------------------------------------------------------------------------- build
    @classmethod
    def from_scenario(cls, scenario, simulator_config: Optional[Mapping[str, Any]] = None,
                      rng: Union[np.random.Generator, int, None] = None) -> Crowd:
        """The initial crowd of ``scenario`` (a :class:`~dra_mppi_ros.task.Scenario`; its crowd sections checked first:
        :func:`.checks.check_crowd`).

        ``simulator_config``: social-force parameters (``config/simulator.yaml``), updated by the
        scenario's own ``simulator`` overrides.
        """
        from dra_mppi_ros.simulation.checks import check_crowd

        check_crowd(scenario)
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        peds = scenario.pedestrians
        corridor = Corridor.from_scenario(scenario)
        config = dict(simulator_config or {})
        config.update(scenario.data.get("simulator") or {})
        params = SocialForceParameters.from_config(config, source="simulator")
        layout = SpawnLayout.from_config(peds.spawn, corridor, tuple(scenario.start[:2]),
                                         robot_goal=tuple(scenario.goal))
        count = int(peds.count)
        positions, directions = layout.initial(count, rng)
        speed_distribution = {
            "mean": peds.preferred_speed_mean, "std": peds.preferred_speed_std,
            "low": peds.preferred_speed_min, "high": peds.preferred_speed_max,
        }
        speeds = draw_preferred_speeds(count, rng=rng, **speed_distribution)
        goals = layout.initial_goals(positions, directions)
        if layout.circle:  # towards the goal; corridor walkers along +-x
            to_goal = goals - positions
            heading = to_goal / np.maximum(np.linalg.norm(to_goal, axis=1, keepdims=True), 1e-9)
        else:
            heading = np.stack((directions, np.zeros(count)), axis=1)
        velocities = speeds[:, None] * heading
        return cls(
            positions, velocities, goals, speeds,
            dt=scenario.sim_dt, corridor=corridor, model=peds.model, radius=peds.radius, params=params,
            noise_std=peds.noise_std, noise_step=peds.noise_step,
            switch_probability=peds.switch_probability, chain_step=peds.chain_step,
            diagonal_y_sign=peds.diagonal_y_sign, rng=rng, directions=directions, layout=layout,
            speed_distribution=speed_distribution, frame_id=scenario.frame_id,
        )

    # ---------------------------------------------------------------------------------- queries
    @property
    def count(self) -> int:
        return int(self.positions.shape[0])

    def chain_velocities(self) -> np.ndarray:
        """Markov-chain velocities ``v0 B`` [N, 2] for the current chain states."""
        inv_sqrt2 = 1.0 / math.sqrt(2.0)
        bx = np.where(self.diagonal, inv_sqrt2, 1.0) * self.directions
        by = np.where(self.diagonal, inv_sqrt2 * self.diagonal_y_sign, 0.0)
        return self.preferred_speeds[:, None] * np.stack((bx, by), axis=1)

    def snapshot(self) -> AgentSnapshot:
        """Ground truth at :attr:`time`: positions and the model's velocity state of every pedestrian."""
        agents = [
            AgentState(id=int(self.ids[i]), position=self.positions[i].copy(), velocity=self.velocities[i].copy(),
                       radius=self.radius)
            for i in range(self.count)
        ]
        return AgentSnapshot(stamp=self.time, agents=agents, frame_id=self.frame_id)

    # ---------------------------------------------------------------------------------- dynamics
    def step(self, robot_position: Optional[np.ndarray] = None, robot_velocity: Optional[np.ndarray] = None) -> None:
        """Advance one step ``dt``. The robot (position, velocity [2] each) is avoided as an agent (unimodal)."""
        n = self.count
        if n and self.step_index % self.noise_steps == 0:
            self.noise = self.rng.normal(0.0, self.noise_std, size=(n, 2)) if self.noise_std > 0 else np.zeros((n, 2))
        if self.model == "unimodal":
            self._social_force_update(robot_position, robot_velocity)
        else:
            if n and self.step_index % self.chain_steps == 0:
                horizontal = ~self.diagonal
                switch = (self.rng.random(n) < self.switch_probability) & horizontal
                self.stats["chain_trials"] += int(horizontal.sum())
                self.stats["chain_switches"] += int(switch.sum())
                self.diagonal |= switch
            self.velocities = self.chain_velocities()
        self.positions = self.positions + (self.velocities + self.noise) * self.dt
        self._enforce_walls()
        self.step_index += 1
        self.time = self.step_index * self.dt
        self._handle_arrivals()

    def _social_force_update(self, robot_position, robot_velocity) -> None:
        if self.count == 0:
            return
        walls = (self.corridor.y_min, self.corridor.y_max) if self.corridor.walls else None
        self.velocities = velocity_update(self.positions, self.velocities, self.goals, self.preferred_speeds,
                                          self.params, self.dt, robot_position, robot_velocity, walls, self.radius,
                                          compiled=self.compiled)

    def _enforce_walls(self) -> None:
        if not self.corridor.walls:
            return
        lo, hi = self.corridor.y_min + self.radius, self.corridor.y_max - self.radius
        y = self.positions[:, 1]
        below, above = y < lo, y > hi
        touched = below | above
        if not touched.any():
            return
        self.stats["wall_contacts"] += int(touched.sum())
        self.positions[:, 1] = np.clip(y, lo, hi)
        vy = self.velocities[:, 1]
        self.velocities[:, 1] = np.where(below, np.maximum(vy, 0.0), np.where(above, np.minimum(vy, 0.0), vy))
        if self.model == "multimodal":
            self.diagonal &= ~touched
            self.velocities = self.chain_velocities()

    def _handle_arrivals(self) -> None:
        if self.layout is None or self.count == 0:
            return
        arrived = self.layout.arrived(self.positions, self.directions, self.goals)
        if not arrived.any():
            return
        self.stats["arrivals"] += int(arrived.sum())
        if not self.layout.respawn:
            keep = ~arrived
            for name in ("ids", "positions", "velocities", "goals", "preferred_speeds", "directions",
                         "diagonal", "noise"):
                setattr(self, name, getattr(self, name)[keep])
            return
        if self.layout.circle:  # turn round: walk back across the circle (same pedestrian)
            self.goals[arrived] = self.layout.circle_goals(self.positions[arrived])
            self.directions[arrived] = -self.directions[arrived]
            return
        for i in np.flatnonzero(arrived):
            others = self.positions[np.arange(self.count) != i]
            self.positions[i] = self.layout.entry_position(self.directions[i], others, self.rng)
            if self.speed_distribution:
                self.preferred_speeds[i] = draw_preferred_speeds(1, rng=self.rng, **self.speed_distribution)[0]
            self.goals[i] = (self.layout.goal_x(self.directions[i : i + 1])[0], self.positions[i, 1])
            self.velocities[i] = (self.preferred_speeds[i] * self.directions[i], 0.0)
            self.diagonal[i] = False
            self.ids[i] = self.next_id
            self.next_id += 1
