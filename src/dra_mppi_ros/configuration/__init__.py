"""Configuration as data: YAML files validated against declared schemas.

Each core module declares a :class:`Schema` next to the code that uses it (``PLANNER_SCHEMA`` in
``dra_mppi_ros.planning.config`` and so on); :func:`load_yaml` + :meth:`Schema.validate` turn a file
or a rosparam dictionary into a plain dict with defaults filled in, or raise :class:`ConfigError`
naming the offending key. All YAML is read through :func:`parse_yaml` (``load_yaml`` for files), which
also rejects a key given twice in one mapping, naming the key and its lines. The default files of ``config/``
are :func:`render_yaml` of their schemas (:mod:`dra_mppi_ros.tools.config_files` lists them,
``scripts/write_configs`` writes them).
"""

from __future__ import annotations

from dra_mppi_ros.configuration.errors import ConfigError
from dra_mppi_ros.configuration.files import config_path, deep_merge
from dra_mppi_ros.configuration.render import render_yaml
from dra_mppi_ros.configuration.schema import Field, Schema, load_validated, load_yaml, schema_dataclass, section_of
from dra_mppi_ros.configuration.yaml_io import parse_yaml, parse_yaml_mapping

__all__ = ["ConfigError", "Field", "Schema", "config_path", "deep_merge", "load_yaml", "load_validated", "parse_yaml",
           "parse_yaml_mapping", "render_yaml", "schema_dataclass", "section_of"]
