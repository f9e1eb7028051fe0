"""The corridor: an axis-aligned strip ``x_min <= x <= x_max`` between walls at ``y_min`` and ``y_max``.

With ``walls`` false the strip is open space: nobody feels or hits a wall (pedestrians, the robot, the
planner); the bounds only delimit where pedestrians spawn and re-enter (scenario ``corridor.walls``).
"""

from __future__ import annotations

import numpy as np

from dra_mppi_ros.configuration import ConfigError, schema_dataclass
from dra_mppi_ros.task.scenario import CORRIDOR_SCHEMA


@schema_dataclass(CORRIDOR_SCHEMA)
class Corridor:
    """Corridor bounds (m; defaults: the scenario's ``corridor`` section,
    :data:`~dra_mppi_ros.task.scenario.CORRIDOR_SCHEMA`). Pedestrians walk along x; the walls are the lines
    ``y = y_min`` and ``y = y_max``."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    walls: bool

    def __post_init__(self) -> None:
        if not (self.x_max > self.x_min and self.y_max > self.y_min):
            raise ConfigError(
                "corridor: need x_min < x_max and y_min < y_max, got x [%r, %r], y [%r, %r]"
                % (self.x_min, self.x_max, self.y_min, self.y_max)
            )

    @classmethod
    def from_scenario(cls, scenario) -> Corridor:
        c = scenario.corridor
        return cls(c.x_min, c.x_max, c.y_min, c.y_max, bool(c.walls))

    @property
    def width(self) -> float:
        return self.y_max - self.y_min

    def wall_distance(self, positions: np.ndarray) -> np.ndarray:
        """Distance (m) of each position [N, 2] to the nearer wall [N] (negative outside the walls; inf in open
        space)."""
        if not self.walls:
            return np.full(np.asarray(positions).shape[:-1], np.inf)
        y = np.asarray(positions, dtype=float)[..., 1]
        return np.minimum(y - self.y_min, self.y_max - y)
