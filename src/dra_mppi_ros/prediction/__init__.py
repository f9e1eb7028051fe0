"""Pedestrian prediction: forecasts of tracked agents as mixtures of Gaussians over the horizon.

Usage::

    from dra_mppi_ros.prediction import make_predictor, PREDICTORS, PREDICTOR_SCHEMA
    predictor = make_predictor({"name": "markov_chain", "noise_std": 0.3})  # or predictor_from_yaml(path)
    prediction = predictor.predict(snapshot)   # AgentSnapshot -> MixturePrediction

Predictors: ``constant_velocity`` (one Gaussian per agent) and ``markov_chain`` (the paper's
horizontal/diagonal chain, one mode per block of switching times).

Uncertainty (``uncertainty``): ``paper``, the paper's noise model ``(i + 1) dt^2 s^2 I``, or ``calibrated``,
per-step covariances learnt online from the predictor's own forecast errors (:mod:`.calibration`; the paper's
model is its prior). A calibrated predictor keeps state between ``predict`` calls: one instance per stream of
snapshots.
"""

from __future__ import annotations

from dra_mppi_ros.prediction.base import AgentArrays, Predictor
from dra_mppi_ros.prediction.calibration import ResidualCalibrator
from dra_mppi_ros.prediction.config import (
    CALIBRATION_SCHEMA,
    MARKOV_CHAIN_SCHEMA,
    PREDICTOR_NAMES,
    PREDICTOR_SCHEMA,
    UNCERTAINTY_MODELS,
)
from dra_mppi_ros.prediction.constant_velocity import ConstantVelocityPredictor
from dra_mppi_ros.prediction.markov_chain import (
    MarkovChainPredictor,
    direction_vectors,
    first_switch_probabilities,
    mode_weights,
    switch_probability_over,
)
from dra_mppi_ros.prediction.registry import PREDICTORS, make_predictor, predictor_from_yaml

__all__ = [
    "AgentArrays",
    "CALIBRATION_SCHEMA",
    "ConstantVelocityPredictor",
    "MARKOV_CHAIN_SCHEMA",
    "MarkovChainPredictor",
    "PREDICTORS",
    "PREDICTOR_NAMES",
    "PREDICTOR_SCHEMA",
    "Predictor",
    "ResidualCalibrator",
    "UNCERTAINTY_MODELS",
    "direction_vectors",
    "first_switch_probabilities",
    "make_predictor",
    "mode_weights",
    "predictor_from_yaml",
    "switch_probability_over",
]
