# Pedestrian tracker (dra_mppi_ros.tracking.MultiTargetTracker), validated by TRACKER_SCHEMA.
# One constant-velocity Kalman filter per pedestrian, state [x, y, vx, vy].
#
# Generated from dra_mppi_ros.tracking.config.TRACKER_SCHEMA by scripts/write_configs; do not edit it here: edit the
# schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

# std of the white-noise acceleration of the constant-velocity model (m/s^2); Q = Q_discrete_white_noise(dim=2, dt,
# var=std^2) per axis; range >= 1e-06
process_noise_std: 0.5
measurement_noise_std: 0.05  # std of a detected position per axis (m); R = std^2 I; range >= 1e-06
initial_velocity_std: 1.5    # std of the velocity of a newborn track (m/s), its velocity starts at 0; range >= 1e-06
# unlabelled input: a detection may join a track when its squared Mahalanobis distance is below the chi^2 (2 dof)
# quantile of this probability (0.999999 -> 27.6; 0.999, 13.8, lost a pedestrian turning round or onto a diagonal, whose
# new track then starts at velocity 0: 38 tracks for 15 pedestrians in the circle crossing against 22,
# docs/results/sweep.md round 6); range [0.5, 0.999999999999]
gate_probability: 0.999999
# a tentative track is confirmed (born, published) after this many consecutive hits; a miss before that discards it;
# range >= 1
confirmation_hits: 3
deletion_timeout: 1.0        # a track without updates for longer than this is deleted (s); range >= 0
agent_radius: 0.3            # radius published with every track (m), paper: 0.3; range >= 0
