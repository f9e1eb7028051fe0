# Social-force crowd (dra_mppi_ros.simulation.social_force), validated by SIMULATOR_SCHEMA.
# A scenario's `simulator:` section overrides any of these keys for that scenario.
# Sources: libpedsim (C. Gloor) as shipped with pedsim_ros (ped_agent.cpp, ped_waypoint.cpp), the pedsim_ros
# simulator's force factors, Helbing & Molnar, Phys. Rev. E 51 (1995), Moussaid et al., Proc. R. Soc. B 276 (2009).
relaxation_time: 0.5        # tau (s) to relax to the desired velocity: pedsim relaxationTime, Helbing & Molnar 0.5
desired_factor: 1.0         # weight of the desired force: pedsim forceFactorDesired
social_factor: 5.0          # weight of the agent-agent force (m/s^2): pedsim_ros force_social 5 (libpedsim 2.1)
lambda_importance: 2.0      # weight of the velocity difference in the interaction vector: pedsim, Moussaid 2009
gamma: 0.35                 # B = gamma |t| (s): pedsim, Moussaid 2009
n: 2.0                      # angular width of the sideways force: pedsim, Moussaid 2009
n_prime: 3.0                # angular width of the deceleration force: pedsim, Moussaid 2009
neighbor_range: 10.0        # agents farther than this (m) exert no force: pedsim neighborhoodRange
obstacle_factor: 10.0       # weight of the wall force (m/s^2): pedsim forceFactorObstacle, Helbing & Molnar U0 = 10
obstacle_sigma: 0.2         # range of the wall force (m): pedsim_ros sigma_obstacle 0.2, Helbing & Molnar R (libpedsim 0.8)
max_speed_factor: 1.3       # speed cap = factor x preferred speed: Helbing & Molnar v_max = 1.3 v0 (libpedsim 1.0)
robot_distance_scale: 1.0   # >1 makes pedestrians avoid the robot from farther away (pedsim_ros robot scaling: 5)
