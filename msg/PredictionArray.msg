# Forecasts for all agents, made at header.stamp, positions in header.frame_id.
std_msgs/Header header
Prediction[] predictions
