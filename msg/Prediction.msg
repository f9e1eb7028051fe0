# Probabilistic forecast of one agent over the planning horizon as a mixture of Gaussians.
# Step i (0-based) of the horizon is at time header.stamp + (i + 1) * dt of the enclosing PredictionArray.
# Arrays are flattened row-major: means[(m * steps + i) * 2 + c], covariances[(m * steps + i) * 4 + r * 2 + c].
uint64 id                         # agent id, as in AgentArray
float64 radius                    # agent collision radius [m]
float64 dt                        # time between prediction steps [s]
uint32 steps                      # number of prediction steps T
float64[] weights                 # mode weights, one per mode, sum to 1 (N_m = len(weights))
float64[] means                   # per mode and step, mean position (x, y) [m], length N_m * T * 2
float64[] covariances             # per mode and step, 2x2 position covariance [m^2], length N_m * T * 4
