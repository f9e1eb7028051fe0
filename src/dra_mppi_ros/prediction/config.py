"""Predictor parameters: :data:`PREDICTOR_SCHEMA` (``config/predictor.yaml``: its rendering, scripts/write_configs)."""

from __future__ import annotations

from dra_mppi_ros.configuration import Field, Schema

#: Names of the registered predictors (:data:`dra_mppi_ros.prediction.PREDICTORS`).
PREDICTOR_NAMES = ("constant_velocity", "markov_chain")

MARKOV_CHAIN_SCHEMA = Schema(
    {
        "switch_probability": Field(
            "float", 0.025,
            "probability per step of dt that a horizontally walking pedestrian turns diagonal (paper: 0.025); "
            "the diagonal state is absorbing", minimum=0.0, maximum=1.0,
        ),
        "switch_interval": Field(
            "int", 5, "steps per mode: mode b holds the first switches in steps [b*k, (b+1)*k), the last mode "
            "also 'no switch in the horizon'; T=20, k=5 -> 4 modes (paper)", minimum=1,
        ),
        "diagonal_y_sign": Field(
            "int", 1, "sign of y along the diagonal B = [1/sqrt2, +-1/sqrt2] (x keeps the sign of vx)",
            choices=(1, -1),
        ),
        "infer_state_from_heading": Field(
            "bool", True,
            "a pedestrian heading closer to the diagonal than to the horizontal (> 22.5 deg) is taken to be "
            "in the diagonal state already: one diagonal mode with weight 1 along its own y sign. false: every agent "
            "starts horizontal (the paper's text); a pedestrian that has turned is then forecast walking straight on "
            "(90% SR vs 100% at 8 pedestrians)",
        ),
    },
    doc="Markov-chain mixture predictor (paper: Pedestrians with Mixture of Gaussians).",
)

#: Ways the predictors set their covariances (``uncertainty``).
UNCERTAINTY_MODELS = ("paper", "calibrated")

CALIBRATION_SCHEMA = Schema(
    {
        "window": Field("int", 300, "residuals kept per horizon step and context (sliding window)", minimum=1),
        "prior_weight": Field(
            "float", 20.0, "pseudo-residuals of the prior (the paper's model with noise_std) in each estimate",
            minimum=0.0,
        ),
        "min_samples": Field("int", 30, "residuals of a step before its conformal scale is used", minimum=1),
        "coverage": Field(
            "float", 0.95, "level whose region the conformal scale matches to the recent residuals",
            minimum=0.01, maximum=0.999,
        ),
        "interaction_distance": Field(
            "float", 1.5, "m: a forecast whose agent has another agent this close is calibrated on its own "
            "('close' context); 0: one context", minimum=0.0,
        ),
        "max_gap": Field("float", 0.5, "s: longest track gap interpolated over to check a forecast", minimum=0.0),
        "max_residual_speed": Field(
            "float", 2.5, "m/s: residuals beyond this x elapsed + 0.5 m are tracking errors and dropped",
            minimum=0.0,
        ),
        "add_noise_model": Field(
            "bool", True, "add the paper's noise model (noise_std) to the calibrated covariances: the white "
            "jitter of the motion that the tracked positions, against which residuals are taken, smooth out",
        ),
        "min_speed": Field(
            "float", 0.2, "m/s: slower agents' residuals are taken in the world frame, not the heading frame",
            minimum=0.0,
        ),
        "offline": Field(
            "str", None, "a residual set from recorded runs of the deployment's crowd (scripts/calibrate_predictor; "
            ".npz, a path as given or under config/): its residuals join every estimate beside the online window, "
            "so that the region starts calibrated and keeps the rare large errors (pedestrians turning round) the "
            "window has not seen yet; null: online only", nullable=True,
        ),
        "offline_weight": Field(
            "float", 1.0, "total weight of the offline set per step and context, in windows (1: as much as a full "
            "window of online residuals)", minimum=0.0,
        ),
    },
    doc="Calibrated uncertainty (uncertainty: calibrated): online per-step residual covariances "
        "(dra_mppi_ros.prediction.calibration).",
)

PREDICTOR_SCHEMA = Schema(
    {
        "name": Field("str", "constant_velocity", "predictor to use", choices=PREDICTOR_NAMES),
        "horizon": Field("int", 20, "prediction steps T (paper: 20)", minimum=1),
        "dt": Field("float", 0.2, "seconds per step (paper: 0.2, the planner's)", minimum=1e-6),
        "noise_std": Field(
            "float", 0.3,
            "std s of the velocity noise w_t (m/s), Sigma_w = s^2 I; step i adds (i+1) dt^2 Sigma_w "
            "(paper: 0.3 in simulation, 0.1 on the real robot)", minimum=1e-6,
        ),
        "uncertainty": Field(
            "str", "calibrated",
            "paper: Sigma_i = (i+1) dt^2 s^2 I (the paper's model); calibrated: per-step covariances learnt online "
            "from the predictor's own forecast errors, the paper's model as their prior (calibration section)",
            choices=UNCERTAINTY_MODELS,
        ),
        "calibration": CALIBRATION_SCHEMA,
        "include_tracker_covariance": Field(
            "bool", False,
            "add the tracker's uncertainty: position cov + (i+1)^2 dt^2 velocity cov",
        ),
        "markov_chain": MARKOV_CHAIN_SCHEMA,
    },
    doc="Pedestrian predictors producing MixturePrediction (dra_mppi_ros.prediction).",
)
