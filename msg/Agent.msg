# One tracked or simulated pedestrian (fields follow pedsim_msgs/AgentState where they overlap).
# Frame: the header.frame_id of the enclosing AgentArray (usually "odom" or "map").
uint64 id                         # stable agent id (track id, mocap label or simulator index)
string type                       # free-form class, e.g. "pedestrian"; empty when unknown
geometry_msgs/Pose pose           # position [m] and heading (orientation along velocity) in the array frame
geometry_msgs/Twist twist         # linear.x/linear.y: velocity [m/s] in the array frame; angular unused
float64 radius                    # collision radius [m]
float64[4] position_covariance    # row-major 2x2 covariance of (x, y) [m^2]; all zero when unknown
float64[4] velocity_covariance    # row-major 2x2 covariance of (vx, vy) [m^2/s^2]; all zero when unknown
