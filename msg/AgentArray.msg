# A set of agents observed or simulated at one instant.
std_msgs/Header header            # stamp: time of the observation; frame_id: frame of all agents' poses
Agent[] agents                    # one entry per agent, in no particular order
