"""Live tuning of a running MPPI planner (dynamic_reconfigure): what can change between steps, validated."""

from __future__ import annotations

from typing import Any, Dict, Mapping

from dra_mppi_ros.configuration import ConfigError
from dra_mppi_ros.planning.config import merge_config, validate_planner_config


class LiveTuning:
    """Mixin of :class:`~dra_mppi_ros.planning.planner.MppiPlanner`: ``self.config`` and ``_apply_live(cfg)``."""

    #: What a running planner can change between steps (:meth:`retune`): name -> key path in the config.
    LIVE_KEYS = {"risk_threshold": ("risk_threshold",), "risk_soft": ("cost", "risk_soft"),
                 "risk_hard": ("cost", "risk_hard"), "v_ref": ("cost", "v_ref"), "estimator": ("estimator",)}

    config: Dict[str, Any]
    estimator_name: str

    def _apply_live(self, cfg: Dict[str, Any]) -> None:
        raise ConfigError("live tuning is not supported by %s" % type(self).__name__)

    def live_values(self) -> Dict[str, Any]:
        """The current values of :attr:`LIVE_KEYS` (``estimator``: the one dra_mppi runs or would run)."""
        out = {}
        for name, path in self.LIVE_KEYS.items():
            value: Any = self.config
            for key in path:
                value = value[key]
            out[name] = value
        if self.estimator_name:
            out["estimator"] = self.estimator_name
        elif out["estimator"] is None:  # vanilla MPPI runs none: report what dra_mppi would run
            from dra_mppi_ros import risk

            out["estimator"] = risk.DEFAULT_METHOD
        return out

    def retune(self, changes: Mapping[str, Any]) -> Dict[str, Any]:
        """Apply ``changes`` (names of :attr:`LIVE_KEYS` -> values) between two steps, validated by the planner
        schema exactly like the YAML; a rejected value raises :class:`ConfigError` naming the key and changes
        nothing. Returns :meth:`live_values` after the change."""
        unknown = sorted(set(changes) - set(self.LIVE_KEYS))
        if unknown:
            raise ConfigError("live tuning: unknown key(s) %s (tunable: %s)" % (
                ", ".join(repr(k) for k in unknown), ", ".join(self.LIVE_KEYS)))
        overrides: Dict[str, Any] = {}
        for name, value in changes.items():
            *parents, leaf = self.LIVE_KEYS[name]
            node = overrides
            for key in parents:
                node = node.setdefault(key, {})
            node[leaf] = value
        self._apply_live(validate_planner_config(merge_config(self.config, overrides), source="live tuning"))
        return self.live_values()
