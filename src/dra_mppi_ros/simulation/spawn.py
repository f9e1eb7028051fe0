"""Where pedestrians enter the corridor: the initial crowd and the re-entry of those who arrived.

Layout (scenario ``pedestrians.spawn``, validated by :data:`SPAWN_SCHEMA`): a fraction of the
pedestrians walks in the robot's direction (+x) and starts ahead of it, so the robot overtakes them;
the others walk towards the robot (-x) and start farther down the corridor, so the robot meets them
head-on. Every pedestrian's goal is the opposite end of the corridor, in its own lane (the spawn y).
A pedestrian who reaches its goal re-enters at its own end as a new person (new id, new lane and
preferred speed), so the number of pedestrians, hence the density, stays constant for the whole run
(``respawn: false`` removes arrivals instead). Positions are drawn by rejection sampling with a
minimum separation (the last draw is kept when a crowded layout leaves no free spot).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Optional, Tuple

import numpy as np

from dra_mppi_ros.configuration import ConfigError, Field, Schema
from dra_mppi_ros.simulation.corridor import Corridor

SPAWN_SCHEMA = Schema(
    {
        "forward_fraction": Field(
            "float", 0.5, "fraction of pedestrians walking with the robot (+x); the rest walk towards it",
            minimum=0.0, maximum=1.0,
        ),
        "forward_x": Field(
            "list", [3.0, 15.0], "x range (m) of the initial positions of +x walkers (overtaken by the robot)",
            item="float", length=2,
        ),
        "backward_x": Field(
            "list", [10.0, 40.0], "x range (m) of the initial positions of -x walkers (met head-on)",
            item="float", length=2,
        ),
        "wall_clearance": Field(
            "float", 0.6, "spawn centres keep this distance (m) from the walls", minimum=0.0,
        ),
        "min_separation": Field("float", 1.0, "spawn centres keep this distance (m) from each other", minimum=0.0),
        "robot_clearance": Field(
            "float", 2.0, "initial positions keep this distance (m) from the robot's start", minimum=0.0,
        ),
        "respawn": Field(
            "bool", True, "an arrival re-enters at its own end as a new pedestrian (else it leaves the run)",
        ),
        "goal_margin": Field(
            "float", 0.5, "a pedestrian has arrived when this close (m, along x) to the opposite end", minimum=0.0,
        ),
        "max_tries": Field("int", 50, "rejection-sampling draws per pedestrian", minimum=1),
    },
    doc="Crowd spawn layout (dra_mppi_ros.simulation.spawn).",
)


@dataclass(frozen=True)
class SpawnLayout:
    """Validated :data:`SPAWN_SCHEMA` values plus the corridor and the robot's start."""

    corridor: Corridor
    robot_start: Tuple[float, float] = (0.0, 0.0)
    forward_fraction: float = 0.5
    forward_x: Tuple[float, float] = (3.0, 15.0)
    backward_x: Tuple[float, float] = (10.0, 40.0)
    wall_clearance: float = 0.6
    min_separation: float = 1.0
    robot_clearance: float = 2.0
    respawn: bool = True
    goal_margin: float = 0.5
    max_tries: int = 50

    @classmethod
    def from_config(cls, config: Optional[Mapping[str, Any]], corridor: Corridor,
                    robot_start: Tuple[float, float] = (0.0, 0.0), source: str = "pedestrians.spawn") -> SpawnLayout:
        values = SPAWN_SCHEMA.validate(dict(config or {}), source=source)
        for key in ("forward_x", "backward_x"):
            lo, hi = values[key]
            if lo > hi:
                raise ConfigError("%s: %s: lower bound %r above upper bound %r" % (source, key, lo, hi))
            values[key] = (lo, hi)
        if 2.0 * values["wall_clearance"] >= corridor.width:
            raise ConfigError(
                "%s: wall_clearance %r leaves no room in a %r m wide corridor"
                % (source, values["wall_clearance"], corridor.width)
            )
        return cls(corridor=corridor, robot_start=(float(robot_start[0]), float(robot_start[1])), **values)

    # ------------------------------------------------------------------------------------------
    def lane_range(self) -> Tuple[float, float]:
        return self.corridor.y_min + self.wall_clearance, self.corridor.y_max - self.wall_clearance

    def initial(self, count: int, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """``(positions [count, 2], directions [count])`` of the initial crowd; direction +1 walks +x.

        The first ``round(count * forward_fraction)`` pedestrians walk +x, the others -x.
        """
        n_forward = int(round(count * self.forward_fraction))
        directions = np.where(np.arange(count) < n_forward, 1.0, -1.0)
        positions = np.zeros((count, 2))
        robot = np.asarray(self.robot_start, dtype=float)
        y_lo, y_hi = self.lane_range()
        for i in range(count):
            x_lo, x_hi = self.forward_x if directions[i] > 0 else self.backward_x
            for _ in range(self.max_tries):
                candidate = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
                if np.linalg.norm(candidate - robot) < self.robot_clearance:
                    continue
                if i and np.min(np.linalg.norm(positions[:i] - candidate, axis=1)) < self.min_separation:
                    continue
                break
            positions[i] = candidate
        return positions, directions

    def entry_position(self, direction: float, others: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Re-entry position [2] at the walker's own end (x_min for +x walkers, x_max for -x walkers)."""
        x = self.corridor.x_min if direction > 0 else self.corridor.x_max
        y_lo, y_hi = self.lane_range()
        for _ in range(self.max_tries):
            candidate = np.array([x, rng.uniform(y_lo, y_hi)])
            if others.shape[0] == 0 or np.min(np.linalg.norm(others - candidate, axis=1)) >= self.min_separation:
                break
        return candidate

    def goal_x(self, directions: np.ndarray) -> np.ndarray:
        """Goal x [N]: the opposite end of the corridor for each walking direction [N]."""
        return np.where(directions > 0, self.corridor.x_max, self.corridor.x_min)

    def arrived(self, positions: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """[N] bool: within ``goal_margin`` of (or past) the opposite end."""
        x = positions[:, 0]
        return np.where(
            directions > 0, x >= self.corridor.x_max - self.goal_margin, x <= self.corridor.x_min + self.goal_margin
        )
