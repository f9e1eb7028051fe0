"""Where the package's ``config/`` files are: :func:`dra_mppi_ros.configuration.config_path` (one lookup)."""

from __future__ import annotations

from dra_mppi_ros.configuration.files import config_directories, config_path

__all__ = ["config_directories", "config_path"]
