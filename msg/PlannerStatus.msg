# Diagnostics of one planner step, published with every cmd_vel.
uint8 OK=0                        # planned normally
uint8 BRAKING=1                   # commanded zero velocity; see reason (e.g. "predictions stale")
uint8 ERROR=2                     # planning step raised; zero velocity commanded; see reason
uint8 GOAL_REACHED=3              # at the end of the reference path; zero velocity commanded

std_msgs/Header header            # stamp: time of the state the step planned from (a brake: the node's clock
                                  # when it braked, so a brake -> plan transition may step back by the
                                  # odometry's age, < stale_timeout); frame_id: planning frame
string planner                    # planner variant, e.g. "dra_mppi" or "vanilla_mppi"
string estimator                  # risk estimator, e.g. "exact", "monte_carlo"; empty for vanilla_mppi
uint8 status                      # one of the constants above
string reason                     # human-readable explanation ("ok", "braking: predictions stale (0.73 s old)", ...)
float64 compute_time              # wall time of the planning step [s]
float64 temperature               # MPPI temperature beta after the update [cost units]
float64 eta                       # normaliser eta = sum_k exp(-(S_k - rho) / beta) (effective sample size proxy)
float64 min_cost                  # rho = min_k S_k
float64 cp_first                  # joint collision probability of the applied plan at its first step [-]
float64 cp_max                    # max joint collision probability of the applied plan over the horizon [-]
uint32 steps_over_threshold       # number of horizon steps of the applied plan with CP > threshold
uint32 samples_over_threshold     # number of sampled rollouts with CP > threshold at any step
uint32 num_samples                # K, rollouts evaluated
uint32 num_agents                 # agents used in the risk cost
uint32 dropped_agents             # agents dropped for invalid (NaN/inf) predictions
float64 prediction_age            # age of the predictions used [s]; negative when none were used
geometry_msgs/Twist command       # velocity set-point sent on cmd_vel [m/s, rad/s]
