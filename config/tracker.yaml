# Pedestrian tracker (dra_mppi_ros.tracking.MultiTargetTracker), validated by TRACKER_SCHEMA.
# One constant-velocity Kalman filter per pedestrian, state [x, y, vx, vy].
process_noise_std: 0.5       # white-noise acceleration std (m/s^2), Q = Q_discrete_white_noise(2, dt, std^2)
measurement_noise_std: 0.05  # detected position std per axis (m), R = std^2 I
initial_velocity_std: 1.5    # velocity std of a newborn track (m/s); its velocity starts at 0
gate_probability: 0.999      # unlabelled: chi^2 (2 dof) gate on the squared Mahalanobis distance (13.8)
confirmation_hits: 3         # consecutive hits before a track is confirmed and published
deletion_timeout: 1.0        # a track without updates for longer than this is deleted (s)
agent_radius: 0.3            # radius published with each track (m), paper: 0.3
