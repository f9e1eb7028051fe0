"""Predictors by name: :data:`PREDICTORS` and :func:`make_predictor`."""

from __future__ import annotations

import os
from typing import Any, Dict, Mapping, Optional, Type, Union

from dra_mppi_ros.configuration import load_validated
from dra_mppi_ros.prediction.base import Predictor
from dra_mppi_ros.prediction.config import PREDICTOR_NAMES, PREDICTOR_SCHEMA
from dra_mppi_ros.prediction.constant_velocity import ConstantVelocityPredictor
from dra_mppi_ros.prediction.markov_chain import MarkovChainPredictor

#: Predictor classes by their config ``name``.
PREDICTORS: Dict[str, Type[Predictor]] = {
    ConstantVelocityPredictor.name: ConstantVelocityPredictor,
    MarkovChainPredictor.name: MarkovChainPredictor,
}
assert tuple(PREDICTORS) == PREDICTOR_NAMES, "PREDICTOR_SCHEMA's name choices must list PREDICTORS"


def make_predictor(config: Optional[Mapping[str, Any]] = None) -> Predictor:
    """The predictor named by ``config['name']`` (default ``constant_velocity``), configured by ``config``
    (validated by :data:`PREDICTOR_SCHEMA`; unknown keys raise ``ConfigError``)."""
    validated = PREDICTOR_SCHEMA.validate(config, where="predictor")
    return PREDICTORS[validated["name"]](validated)


def predictor_from_yaml(path: Union[str, os.PathLike]) -> Predictor:
    """The predictor configured by a YAML file (``config/predictor.yaml``)."""
    return make_predictor(load_validated(path, PREDICTOR_SCHEMA))
