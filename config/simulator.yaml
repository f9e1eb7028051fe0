# Social-force crowd (dra_mppi_ros.simulation.social_force), validated by SIMULATOR_SCHEMA.
# A scenario's `simulator:` section overrides any of these keys for that scenario.
# Sources: libpedsim (C. Gloor) as shipped with pedsim_ros (ped_agent.cpp, ped_waypoint.cpp), the pedsim_ros
# simulator's force factors, Helbing & Molnar, Phys. Rev. E 51 (1995), Moussaid et al., Proc. R. Soc. B 276 (2009).
#
# Generated from dra_mppi_ros.simulation.social_force.SIMULATOR_SCHEMA by scripts/write_configs; do not edit it here:
# edit the schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

# tau (s): time to relax to the desired velocity; pedsim relaxationTime, Helbing 0.5; range >= 0.001
relaxation_time: 0.5
desired_factor: 1.0        # k_d, weight of the desired force; pedsim forceFactorDesired; range >= 0
# k_s (m/s^2), weight of the agent-agent force; pedsim_ros force_social 5 (libpedsim 2.1); range >= 0
social_factor: 5.0
# lambda (s/m), weight of the velocity difference in t; pedsim after Moussaid 2009; range >= 0
lambda_importance: 2.0
gamma: 0.35                # gamma (s), B = gamma |t|; pedsim after Moussaid 2009; range >= 1e-06
n: 2.0                     # n, angular width of the sideways force; pedsim after Moussaid 2009; range >= 0
n_prime: 3.0               # n', angular width of the deceleration force; pedsim after Moussaid 2009; range >= 0
neighbor_range: 10.0       # agents farther than this (m) exert no social force; pedsim neighborhoodRange; range >= 0
# k_o (m/s^2), weight of the wall force; pedsim forceFactorObstacle (Helbing U0 10); range >= 0
obstacle_factor: 10.0
# sigma_w (m), range of the wall force; pedsim_ros sigma_obstacle 0.2, Helbing & Molnar R 0.2 (libpedsim's 0.8 with k_o
# = 10 pushes every pedestrian of a 6 m corridor onto its centreline); range >= 0.001
obstacle_sigma: 0.2
max_speed_factor: 1.3      # speed cap = factor * preferred speed; Helbing & Molnar 1.3 (pedsim 1.0); range >= 1
# the robot's distance is divided by this in the social force (>1: avoided from farther away); 1 treats the robot as a
# pedestrian, pedsim_ros robot_diff_scaling_factor is 5; range >= 0.001
robot_distance_scale: 1.0
# weight of the robot's social force on pedestrians relative to another pedestrian's: 1 avoids the robot as a
# pedestrian, 0 makes pedestrians oblivious of the robot (they still avoid each other and the walls); range >= 0
robot_force_factor: 1.0
