"""The configuration error type, shared by the schemas and the YAML loader."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value or key is invalid. The message names the file (if any) and the key."""
