# Forecasts for all agents, made at header.stamp, positions in header.frame_id.
std_msgs/Header header            # stamp: time the prediction was made (step i is at stamp + (i+1)*dt); frame_id: frame of all means
Prediction[] predictions          # one entry per predicted agent
