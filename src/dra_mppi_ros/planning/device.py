"""Device policy of the planners: which torch device a configuration's ``device`` names."""

from __future__ import annotations

import torch

from dra_mppi_ros.configuration import ConfigError


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; otherwise ``torch.device(name)`` (must be available)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError("device: %r requested but CUDA is not available" % name)
    return device
