"""Control-noise sampling for MPPI: Halton sequences through the Gaussian inverse CDF, spline-smoothed."""

from __future__ import annotations

from dra_mppi_ros.sampling.halton_spline import HaltonSplineNoise, spline_interpolation_matrix

__all__ = ["HaltonSplineNoise", "spline_interpolation_matrix"]
