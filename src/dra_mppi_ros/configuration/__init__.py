"""Configuration as data: YAML files validated against declared schemas.

Each core module declares a :class:`Schema` next to the code that uses it (``PLANNER_SCHEMA`` in
``dra_mppi_ros.planning.config`` and so on); :func:`load_yaml` + :meth:`Schema.validate` turn a file
or a rosparam dictionary into a plain dict with defaults filled in, or raise :class:`ConfigError`
naming the offending key.
"""

from dra_mppi_ros.configuration.schema import ConfigError, Field, Schema, load_validated, load_yaml

__all__ = ["ConfigError", "Field", "Schema", "load_yaml", "load_validated"]
