"""Where pedestrians enter the corridor: the initial crowd and the re-entry of those who arrived.

Layout (scenario ``pedestrians.spawn``, validated by :data:`SPAWN_SCHEMA`): a fraction of the
pedestrians walks in the robot's direction (+x) and starts ahead of it, so the robot overtakes them;
the others walk towards the robot (-x) and start farther down the corridor, so the robot meets them
head-on. Every pedestrian's goal is the opposite end of the corridor, in its own lane (the spawn y).
A pedestrian who reaches its goal re-enters at its own end as a new person (new id, new lane and
preferred speed), so the number of pedestrians, hence the density, stays constant for the whole run
(``respawn: false`` removes arrivals instead).

Patterns (``pattern``): ``corridor`` (the above, the paper's; with ``corridor.walls: false`` it is
CrowdNav-style *parallel traffic* in open space) and ``circle_crossing`` (CrowdNav's circle crossing,
Chen et al. 2019): pedestrians start on a circle of ``circle_radius`` around ``circle_centre`` (default:
the midpoint of the robot's start and goal), each position moved by a uniform draw within
``circle_noise`` in x and y, and walk to the antipode of their start (through the centre, across the
robot's path); an arrival turns round and walks back to the antipode of where it stands (same
pedestrian, so the density stays constant; ``respawn: false`` removes arrivals instead). Circle starts
keep ``robot_clearance`` from the robot's start *and* goal; the capacity is the number of points
``min_separation`` apart on the circle outside those clearances.

Initial positions are drawn by rejection sampling: at least ``min_separation`` from each other and
``robot_clearance`` from the robot's start. How many pedestrians fit is bounded by a square lattice
of spacing ``min_separation`` over the spawn areas (:meth:`SpawnLayout.capacity`): a scenario asking
for more is rejected when it is loaded, and when rejection sampling finds no free spot for a crowd
within that bound, the whole crowd is placed on free lattice points instead, so every count the
bound allows really spawns with the separation kept. A re-entering pedestrian keeps the last draw
when its end of the corridor is crowded.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Mapping, Optional, Tuple

import numpy as np

from dra_mppi_ros.configuration import ConfigError, Field, Schema, schema_dataclass
from dra_mppi_ros.simulation.corridor import Corridor

LOGGER = logging.getLogger(__name__)

#: Tolerance (in lattice steps) when counting lattice points within a closed interval.
_LATTICE_EPS = 1e-9

PATTERNS = ("corridor", "circle_crossing")

SPAWN_SCHEMA = Schema(
    {
        "pattern": Field(
            "str", "corridor", "corridor: lanes along x, +x walkers ahead of the robot, -x walkers met head-on, "
            "re-entry at the ends; circle_crossing: CrowdNav's circle, each walking to the antipode", choices=PATTERNS,
        ),
        "circle_radius": Field("float", 6.0, "circle_crossing: radius (m) of the start circle", minimum=0.0,
                               exclusive_minimum=True),
        "circle_centre": Field(
            "list", None, "circle_crossing: centre [x, y] (m); null: the midpoint of robot.start and robot.goal",
            item="float", length=2, nullable=True,
        ),
        "circle_noise": Field(
            "float", 0.5, "circle_crossing: each start moved by U(-noise, noise) in x and y (m), CrowdNav 0.5",
            minimum=0.0,
        ),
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


@schema_dataclass(SPAWN_SCHEMA)
class SpawnLayout:
    """Validated :data:`SPAWN_SCHEMA` values (defaults and docs: the schema's) plus the corridor and the robot's
    start and goal."""

    corridor: Corridor
    robot_start: Tuple[float, float] = (0.0, 0.0)
    forward_fraction: float
    forward_x: Tuple[float, float]
    backward_x: Tuple[float, float]
    wall_clearance: float
    min_separation: float
    robot_clearance: float
    respawn: bool
    goal_margin: float
    max_tries: int
    pattern: str
    circle_radius: float
    circle_centre: Optional[Tuple[float, float]]
    circle_noise: float
    robot_goal: Optional[Tuple[float, float]] = None

    @classmethod
    def from_config(cls, config: Optional[Mapping[str, Any]], corridor: Corridor,
                    robot_start: Tuple[float, float] = (0.0, 0.0), where: str = "pedestrians.spawn",
                    source: str = "", robot_goal: Optional[Tuple[float, float]] = None) -> SpawnLayout:
        """Validate ``config`` (the scenario's ``pedestrians.spawn``); errors name ``where``.key and
        the file ``source`` when given. ``robot_goal`` (circle_crossing: the default centre, kept clear)."""
        prefix = (source + ": ") if source else ""
        if config is not None and not isinstance(config, Mapping):
            raise ConfigError("%s%s: expected a mapping, got %r" % (prefix, where, config))
        values = SPAWN_SCHEMA.validate(dict(config or {}), where=where, source=source)
        for key in ("forward_x", "backward_x"):
            lo, hi = values[key]
            if lo > hi:
                raise ConfigError("%s%s.%s: lower bound %r above upper bound %r" % (prefix, where, key, lo, hi))
            values[key] = (lo, hi)
        if 2.0 * values["wall_clearance"] >= corridor.width:
            raise ConfigError(
                "%s%s.wall_clearance: %r leaves no room in a %r m wide corridor (corridor.y_min %r, corridor.y_max %r)"
                % (prefix, where, values["wall_clearance"], corridor.width, corridor.y_min, corridor.y_max)
            )
        if values["circle_centre"] is not None:
            values["circle_centre"] = (float(values["circle_centre"][0]), float(values["circle_centre"][1]))
        elif values["pattern"] == "circle_crossing":
            goal = robot_start if robot_goal is None else robot_goal
            values["circle_centre"] = (0.5 * (robot_start[0] + goal[0]), 0.5 * (robot_start[1] + goal[1]))
        goal = None if robot_goal is None else (float(robot_goal[0]), float(robot_goal[1]))
        return cls(corridor=corridor, robot_start=(float(robot_start[0]), float(robot_start[1])), robot_goal=goal,
                   **values)

    @property
    def circle(self) -> bool:
        return self.pattern == "circle_crossing"

    # ------------------------------------------------------------------------------------------
    def lane_range(self) -> Tuple[float, float]:
        return self.corridor.y_min + self.wall_clearance, self.corridor.y_max - self.wall_clearance

    def split(self, count: int) -> Tuple[int, int]:
        """``(walking +x, walking -x)`` in a crowd of ``count``: ``round(count * forward_fraction)`` walk +x."""
        n_forward = int(round(count * self.forward_fraction))
        return n_forward, count - n_forward

    def initial(self, count: int, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
        """``(positions [count, 2], directions [count])`` of the initial crowd; direction +1 walks +x.

        The first ``round(count * forward_fraction)`` pedestrians walk +x, the others -x. Raises
        :class:`ConfigError` when ``count`` exceeds :meth:`capacity` (a scenario loaded with
        :func:`.checks.load_scenario` never does).
        """
        count = int(count)
        capacity = self.capacity()
        if capacity is not None and count > capacity:
            raise ConfigError("pedestrians.count: %d %s" % (count, self.capacity_text(capacity)))
        if self.circle:
            positions = self._circle_initial(count, rng)
            return positions, np.where(self.circle_goals(positions)[:, 0] >= positions[:, 0], 1.0, -1.0)
        n_forward, _ = self.split(count)
        directions = np.where(np.arange(count) < n_forward, 1.0, -1.0)
        positions = np.zeros((count, 2))
        robot = np.asarray(self.robot_start, dtype=float)
        y_lo, y_hi = self.lane_range()
        crowded = False
        for i in range(count):
            x_lo, x_hi = self.forward_x if directions[i] > 0 else self.backward_x
            for _ in range(self.max_tries):
                candidate = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
                if np.linalg.norm(candidate - robot) < self.robot_clearance:
                    continue
                if i and np.min(np.linalg.norm(positions[:i] - candidate, axis=1)) < self.min_separation:
                    continue
                break
            else:
                crowded = True
                if self.min_separation <= 0.0:  # only the robot's clearance can reject: its farthest corner
                    candidate = self._farthest_corner(x_lo, x_hi)
            positions[i] = candidate
        if crowded and self.min_separation > 0.0:
            LOGGER.warning(
                "spawn: no free spot found by %d random draws for one of %d pedestrians; the crowd is placed on "
                "free points of a %.3g m lattice instead", self.max_tries, count, self.min_separation,
            )
            positions = self._lattice_layout(n_forward, count - n_forward, rng)
        return positions, directions

    # ---- circle crossing -------------------------------------------------------------------------
    def _robot_points(self) -> np.ndarray:
        points = [self.robot_start] + ([self.robot_goal] if self.robot_goal is not None else [])
        return np.asarray(points, dtype=float)

    def _circle_lattice(self) -> np.ndarray:
        """Points [P, 2] on the circle, ``min_separation`` apart (chord), clear of the robot's start and goal."""
        r = self.circle_radius
        if self.min_separation <= 0.0:
            n = 360
        elif self.min_separation >= 2.0 * r:
            n = 1
        else:
            n = max(1, int(math.floor(math.pi / math.asin(self.min_separation / (2.0 * r)) + _LATTICE_EPS)))
        angles = 2.0 * math.pi * np.arange(n) / n
        centre = np.asarray(self.circle_centre, dtype=float)
        points = centre + r * np.stack((np.cos(angles), np.sin(angles)), axis=1)
        robot = self._robot_points()
        clear = np.all(np.linalg.norm(points[:, None, :] - robot[None], axis=2) >= self.robot_clearance, axis=1)
        return points[clear]

    def _circle_initial(self, count: int, rng: np.random.Generator) -> np.ndarray:
        centre = np.asarray(self.circle_centre, dtype=float)
        robot = self._robot_points()
        positions = np.zeros((count, 2))
        crowded = False
        for i in range(count):
            for _ in range(self.max_tries):
                angle = rng.uniform(0.0, 2.0 * math.pi)
                candidate = centre + self.circle_radius * np.array([math.cos(angle), math.sin(angle)])
                candidate = candidate + rng.uniform(-self.circle_noise, self.circle_noise, size=2)
                if np.min(np.linalg.norm(robot - candidate, axis=1)) < self.robot_clearance:
                    continue
                if i and np.min(np.linalg.norm(positions[:i] - candidate, axis=1)) < self.min_separation:
                    continue
                break
            else:
                crowded = True
                break
            positions[i] = candidate
        if crowded:
            LOGGER.warning("spawn: no free spot on the circle found by %d random draws for one of %d pedestrians; the "
                           "crowd is placed on evenly spaced free points instead", self.max_tries, count)
            points = self._circle_lattice()
            positions = points[rng.permutation(points.shape[0])[:count]]
        return positions

    def circle_goals(self, positions: np.ndarray) -> np.ndarray:
        """Antipodes [N, 2] of ``positions`` [N, 2] about the circle's centre (circle_crossing goals)."""
        return 2.0 * np.asarray(self.circle_centre, dtype=float) - np.asarray(positions, dtype=float)

    def initial_goals(self, positions: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Goals [N, 2] of an initial crowd: the opposite end in the own lane (corridor) or the antipode (circle)."""
        if self.circle:
            return self.circle_goals(positions)
        return np.stack((self.goal_x(directions), np.asarray(positions, dtype=float)[:, 1]), axis=1)

    # ---- how many pedestrians fit --------------------------------------------------------------
    def capacity(self) -> Optional[int]:
        """The largest crowd :meth:`initial` places with every separation kept (None: no limit).

        The +x walkers need points of the ``forward_x`` area, the -x walkers points of the
        ``backward_x`` area (the two may overlap), where the points are those of a square lattice of
        spacing ``min_separation`` over the lanes (``wall_clearance`` from the walls) that keep
        ``robot_clearance`` from the robot's start.
        """
        if self.circle:
            return None if self.min_separation <= 0.0 and self.robot_clearance <= 0.0 else \
                int(self._circle_lattice().shape[0])
        forward, backward, either = self._lattice_counts()
        fraction = self.forward_fraction
        high = either
        if math.isfinite(forward) and fraction > 0.0:
            high = min(high, (forward + 1.0) / fraction + 1.0)
        if math.isfinite(backward) and fraction < 1.0:
            high = min(high, (backward + 1.0) / (1.0 - fraction) + 1.0)
        if not math.isfinite(high):
            return None

        def fits(count: int) -> bool:
            n_forward, n_backward = self.split(count)
            return n_forward <= forward and n_backward <= backward and count <= either

        # The split grows by at most one walker per direction per added pedestrian: ``fits`` is monotone.
        low, high = 0, int(high)
        while low < high:
            middle = (low + high + 1) // 2
            if fits(middle):
                low = middle
            else:
                high = middle - 1
        return low

    def capacity_text(self, capacity: int) -> str:
        """Why no more than ``capacity`` pedestrians fit, in the scenario's own keys."""
        if self.circle:
            return (
                "pedestrians do not fit the circle; at most %d do: starts pedestrians.spawn.min_separation %g m apart "
                "on a circle of pedestrians.spawn.circle_radius %g m, robot_clearance %g m from robot.start and "
                "robot.goal" % (capacity, self.min_separation, self.circle_radius, self.robot_clearance)
            )
        return (
            "pedestrians do not fit the spawn areas; at most %d do: spawn centres pedestrians.spawn.min_separation "
            "%g m apart, wall_clearance %g m from the walls (corridor.y_min %g, corridor.y_max %g), robot_clearance "
            "%g m from robot.start, a fraction forward_fraction %g walking +x within forward_x [%g, %g], the others "
            "within backward_x [%g, %g]"
            % (capacity, self.min_separation, self.wall_clearance, self.corridor.y_min, self.corridor.y_max,
               self.robot_clearance, self.forward_fraction, self.forward_x[0], self.forward_x[1],
               self.backward_x[0], self.backward_x[1])
        )

    def _clear_of_robot(self, x: float, y: np.ndarray) -> np.ndarray:
        return np.hypot(x - self.robot_start[0], y - self.robot_start[1]) >= self.robot_clearance

    def _farthest_corner(self, x_lo: float, x_hi: float) -> np.ndarray:
        y_lo, y_hi = self.lane_range()
        corners = np.array([[x_lo, y_lo], [x_lo, y_hi], [x_hi, y_lo], [x_hi, y_hi]])
        return corners[int(np.argmax(np.linalg.norm(corners - np.asarray(self.robot_start), axis=1)))]

    def _lattice(self):
        """``(x0, step, rows y [R], forward column range, backward column range)``: column i at x0 + i step."""
        step = self.min_separation
        x0 = min(self.forward_x[0], self.backward_x[0])
        y_lo, y_hi = self.lane_range()
        rows = np.minimum(y_lo + step * np.arange(int(math.floor((y_hi - y_lo) / step + _LATTICE_EPS)) + 1), y_hi)

        def columns(lo: float, hi: float) -> Tuple[int, int]:
            return (int(math.ceil((lo - x0) / step - _LATTICE_EPS)), int(math.floor((hi - x0) / step + _LATTICE_EPS)))

        return x0, step, rows, columns(*self.forward_x), columns(*self.backward_x)

    def _lattice_counts(self) -> Tuple[float, float, float]:
        """Lattice points (see :meth:`capacity`) for +x walkers, for -x walkers, for either (inf: unlimited)."""
        if self.min_separation <= 0.0:  # any number fits wherever a spot keeps the robot's clearance
            def free(x_range: Tuple[float, float]) -> float:
                corner = self._farthest_corner(*x_range)
                clear = np.linalg.norm(corner - np.asarray(self.robot_start)) >= self.robot_clearance
                return math.inf if clear else 0.0

            forward, backward = free(self.forward_x), free(self.backward_x)
            return forward, backward, max(forward, backward)
        x0, step, rows, forward, backward = self._lattice()
        near_lo = int(math.ceil((self.robot_start[0] - self.robot_clearance - x0) / step - _LATTICE_EPS))
        near_hi = int(math.floor((self.robot_start[0] + self.robot_clearance - x0) / step + _LATTICE_EPS))

        def points(first: int, last: int) -> float:
            if last < first:
                return 0.0
            total = (last - first + 1) * rows.size
            for i in range(max(first, near_lo), min(last, near_hi) + 1):
                total -= int(np.count_nonzero(~self._clear_of_robot(x0 + i * step, rows)))
            return float(total)

        n_forward, n_backward = points(*forward), points(*backward)
        shared = points(max(forward[0], backward[0]), min(forward[1], backward[1]))
        return n_forward, n_backward, n_forward + n_backward - shared

    def _lattice_layout(self, n_forward: int, n_backward: int, rng: np.random.Generator) -> np.ndarray:
        """Positions [n_forward + n_backward, 2] on distinct free lattice points: +x walkers first."""
        x0, step, rows, forward, backward = self._lattice()
        xs, ys, in_forward, in_backward = [], [], [], []
        for i in range(min(forward[0], backward[0]), max(forward[1], backward[1]) + 1):
            keep = self._clear_of_robot(x0 + i * step, rows)
            xs.append(np.full(int(np.count_nonzero(keep)), x0 + i * step))
            ys.append(rows[keep])
            in_forward.append(np.full(xs[-1].size, forward[0] <= i <= forward[1]))
            in_backward.append(np.full(xs[-1].size, backward[0] <= i <= backward[1]))
        points = np.stack((np.concatenate(xs), np.concatenate(ys)), axis=1)
        in_forward, in_backward = np.concatenate(in_forward), np.concatenate(in_backward)
        # +x walkers take the points only they may use first, then shared ones; -x walkers the rest of theirs.
        forward_only = rng.permutation(np.flatnonzero(in_forward & ~in_backward))
        shared = rng.permutation(np.flatnonzero(in_forward & in_backward))
        backward_only = np.flatnonzero(~in_forward & in_backward)
        chosen_forward = np.concatenate((forward_only, shared))[:n_forward]
        left = np.concatenate((shared[max(0, n_forward - forward_only.size):], backward_only))
        chosen_backward = rng.permutation(left)[:n_backward]
        chosen = np.concatenate((chosen_forward, chosen_backward)).astype(int)
        count = n_forward + n_backward
        if chosen.size != count:  # capacity() rules this out
            raise ConfigError("pedestrians.count: %d %s" % (count, self.capacity_text(self.capacity() or 0)))
        return points[chosen]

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

    def arrived(self, positions: np.ndarray, directions: np.ndarray,
                goals: Optional[np.ndarray] = None) -> np.ndarray:
        """[N] bool: within ``goal_margin`` of (or past) the opposite end; circle_crossing: within ``goal_margin``
        (at least 0.1 m) of the goal ``goals`` [N, 2]."""
        if self.circle:
            if goals is None:
                raise ValueError("arrived: circle_crossing needs the goals")
            return np.linalg.norm(positions - goals, axis=1) <= max(self.goal_margin, 0.1)
        x = positions[:, 0]
        return np.where(
            directions > 0, x >= self.corridor.x_max - self.goal_margin, x <= self.corridor.x_min + self.goal_margin
        )
