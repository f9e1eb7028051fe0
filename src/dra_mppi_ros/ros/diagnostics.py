"""``/diagnostics`` for the planner node (``diagnostic_msgs/DiagnosticArray`` via ``diagnostic_updater``).

One status, ``<node>: control loop`` (hardware id: the node name), published every ``period`` s from a
:func:`~dra_mppi_ros.ros.guards.safe_timer` (so no clock jump or exception ends it), fed by the node's step
listeners. Its values: the planner status and reason, the control rate achieved over the last
``rate_window`` s against ``~rate``, compute time p50/p90/p99/max over the last ``window`` planning steps,
prediction age, agents used and dropped, the CP of the applied plan, the command, the time since the last step.

Level (the worst of):

- ERROR: planner status ERROR; BRAKING because an input is stale, rejected or invalid, or the control loop
  stalled; compute time p90 >= ``compute_error``; prediction age >= ``age_error``; no step for
  ``step_timeout`` s;
- WARN: any other BRAKING (waiting for inputs, a hold such as "goal cancelled", a clock jump); compute time
  p90 >= ``compute_warn``; prediction age >= ``age_warn``; agents dropped as invalid in the last step; the
  achieved rate outside ``~rate`` x (1 +- ``rate_tolerance``); no step yet;
- OK otherwise (GOAL_REACHED is OK).

:class:`PlannerDiagnostics` holds the logic without rospy objects (tested without a master);
:func:`start_diagnostics` wires it into a running node.
"""

from __future__ import annotations

import collections
import threading
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import numpy as np
import rospy

from dra_mppi_ros.configuration import Field, Schema

DIAGNOSTICS_SCHEMA = Schema(
    {
        "enable": Field("bool", True, "publish /diagnostics"),
        "period": Field("float", 1.0, "publishing period (s)", minimum=0.05),
        "window": Field("int", 100, "planning steps of the compute-time percentiles", minimum=1),
        "rate_window": Field("float", 5.0, "the achieved rate is measured over the steps of this many seconds",
                             minimum=0.0, exclusive_minimum=True),
        "rate_tolerance": Field("float", 0.1, "WARN when the achieved rate is off ~rate by more than this fraction",
                                minimum=0.0),
        "compute_warn": Field("float", 0.1, "WARN when compute time p90 reaches this (s)", minimum=0.0),
        "compute_error": Field("float", 0.2, "ERROR when compute time p90 reaches this (s)", minimum=0.0),
        "age_warn": Field("float", 0.3, "WARN when the prediction age reaches this (s)", minimum=0.0),
        "age_error": Field("float", 0.5, "ERROR when the prediction age reaches this (s)", minimum=0.0),
        "step_timeout": Field("float", 2.0, "ERROR when no control step came for this long (s)", minimum=0.0,
                              exclusive_minimum=True),
    },
    doc="/diagnostics of the planner node",
)

#: diagnostic_msgs/DiagnosticStatus levels.
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
LEVEL_NAMES = {LEVEL_OK: "OK", LEVEL_WARN: "WARN", LEVEL_ERROR: "ERROR"}
STATUS_NAMES = {0: "OK", 1: "BRAKING", 2: "ERROR", 3: "GOAL_REACHED"}
#: Braking reasons that mean the inputs (or the loop) cannot be trusted: ERROR rather than WARN.
INPUT_FAULTS = ("stale", "rejected", "invalid", "stalled")
TASK_NAME = "control loop"


class PlannerDiagnostics:
    """Statistics of the planner's steps and their diagnostic level.

    ``params``: the validated ``~diagnostics``; ``rate``: the node's ``~rate`` (Hz); ``clock``: ROS time (s).
    """

    def __init__(self, params: Dict[str, Any], rate: float, clock: Optional[Callable[[], float]] = None):
        self.params = params
        self.rate = float(rate)
        self._clock = clock if clock is not None else (lambda: rospy.Time.now().to_sec())
        self._lock = threading.Lock()
        self._steps: Deque[float] = collections.deque()  # ROS times of the steps of the rate window
        self._compute: Deque[float] = collections.deque(maxlen=params["window"])
        self._dropped: Deque[int] = collections.deque(maxlen=params["window"])
        self._fields: Optional[Dict[str, Any]] = None
        self._last: Optional[float] = None

    def on_step(self, now: float, fields: Dict[str, Any], result: Any = None) -> None:
        """A step listener of the node."""
        t = self._clock()
        with self._lock:
            if self._last is not None and t < self._last:  # the clock jumped back: the rate starts over
                self._steps.clear()
            self._steps.append(t)
            self._prune(t)
            if result is not None and "compute_time" in fields:
                self._compute.append(float(fields["compute_time"]))
            self._dropped.append(int(fields.get("dropped_agents", 0)))
            self._fields = dict(fields)
            self._last = t

    def _prune(self, t: float) -> None:
        while self._steps and self._steps[0] < t - self.params["rate_window"]:
            self._steps.popleft()

    def achieved_rate(self, t: float) -> Optional[float]:
        """Steps per second over the rate window (None with fewer than two steps)."""
        with self._lock:
            self._prune(t)
            steps = list(self._steps)
        if len(steps) < 2 or steps[-1] <= steps[0]:
            return None
        return (len(steps) - 1) / (steps[-1] - steps[0])

    def evaluate(self, t: Optional[float] = None) -> Tuple[int, str, List[Tuple[str, str]]]:
        """``(level, message, [(key, value), ...])`` at ROS time ``t`` (default: now)."""
        t = self._clock() if t is None else t
        p = self.params
        rate = self.achieved_rate(t)
        with self._lock:
            fields = dict(self._fields) if self._fields is not None else None
            compute = np.array(self._compute, dtype=float)
            dropped_window = int(sum(self._dropped))
            last = self._last
        problems: List[Tuple[int, str]] = []
        values: List[Tuple[str, str]] = []
        if fields is None:
            problems.append((LEVEL_WARN, "no control step yet"))
        else:
            status = int(fields.get("status", 0))
            reason = str(fields.get("reason", ""))
            name = STATUS_NAMES.get(status, str(status))
            if status == 2:
                problems.append((LEVEL_ERROR, "planner error: %s" % reason))
            elif status == 1:
                fault = any(word in reason for word in INPUT_FAULTS)
                problems.append((LEVEL_ERROR if fault else LEVEL_WARN, "braking: %s" % reason))
            age = float(fields.get("prediction_age", -1.0))
            if age >= p["age_error"]:
                problems.append((LEVEL_ERROR, "prediction age %.2f s" % age))
            elif age >= p["age_warn"]:
                problems.append((LEVEL_WARN, "prediction age %.2f s" % age))
            dropped = int(fields.get("dropped_agents", 0))
            if dropped > 0:
                problems.append((LEVEL_WARN, "%d invalid agent(s) dropped" % dropped))
            command = fields.get("command", (0.0, 0.0))
            values += [("status", name), ("reason", reason), ("planner", str(fields.get("planner", ""))),
                       ("estimator", str(fields.get("estimator", ""))), ("prediction age (s)", "%.3f" % age),
                       ("agents", str(int(fields.get("num_agents", 0)))), ("dropped agents", str(dropped)),
                       ("dropped agents (window)", str(dropped_window)),
                       ("cp first", "%.5f" % float(fields.get("cp_first", -1.0))),
                       ("cp max", "%.5f" % float(fields.get("cp_max", -1.0))),
                       ("command v (m/s)", "%.3f" % float(command[0])),
                       ("command omega (rad/s)", "%.3f" % float(command[1]))]
        if last is not None:
            since = t - last
            values.append(("last step age (s)", "%.3f" % since))
            if since >= p["step_timeout"]:
                problems.append((LEVEL_ERROR, "no control step for %.1f s" % since))
        low, high = self.rate * (1.0 - p["rate_tolerance"]), self.rate * (1.0 + p["rate_tolerance"])
        values += [("rate (Hz)", "-" if rate is None else "%.2f" % rate), ("target rate (Hz)", "%.2f" % self.rate)]
        if rate is not None and not low <= rate <= high:
            problems.append((LEVEL_WARN, "rate %.2f Hz outside %.2f..%.2f Hz" % (rate, low, high)))
        if compute.size:
            p50, p90, p99 = np.percentile(compute, [50.0, 90.0, 99.0])
            worst = float(compute.max())
            values += [("compute time p50 (s)", "%.4f" % p50), ("compute time p90 (s)", "%.4f" % p90),
                       ("compute time p99 (s)", "%.4f" % p99), ("compute time max (s)", "%.4f" % worst),
                       ("compute time steps", str(compute.size))]
            if p90 >= p["compute_error"]:
                problems.append((LEVEL_ERROR, "compute time p90 %.3f s" % p90))
            elif p90 >= p["compute_warn"]:
                problems.append((LEVEL_WARN, "compute time p90 %.3f s" % p90))
        level = max([lvl for lvl, _ in problems], default=LEVEL_OK)
        if level == LEVEL_OK:
            message = "%s at %s Hz" % (values[0][1] if fields is not None else "OK",
                                       "-" if rate is None else "%.1f" % rate)
        else:
            message = "; ".join(text for lvl, text in sorted(problems, key=lambda item: -item[0]))
        return level, message, values

    def produce(self, stat: Any) -> Any:
        """The ``diagnostic_updater`` task: fills a ``DiagnosticStatusWrapper``."""
        level, message, values = self.evaluate()
        stat.summary(level, message)
        for key, value in values:
            stat.add(key, value)
        return stat


def start_diagnostics(node: Any, params: Dict[str, Any]) -> Optional[PlannerDiagnostics]:
    """The updater on ``/diagnostics`` (hardware id: the node name), fed by the node's steps and published
    every ``params['period']`` s; None when ``enable`` is false."""
    if not params["enable"]:
        return None
    import diagnostic_updater

    from dra_mppi_ros.ros.guards import safe_timer

    monitor = PlannerDiagnostics(params, node.params["rate"])
    updater = diagnostic_updater.Updater()
    updater.setHardwareID(rospy.get_name())
    updater.add(TASK_NAME, monitor.produce)
    node.step_listeners.append(monitor.on_step)
    monitor.updater = updater
    monitor.timer = safe_timer(params["period"], lambda _event: updater.force_update(), "diagnostics")
    return monitor
