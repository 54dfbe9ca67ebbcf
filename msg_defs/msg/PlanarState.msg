# A vehicle's planar state at one instant, without a header: the message that carries it
# gives the stamp, the world frame and the vehicle (like geometry_msgs/Pose in PoseStamped).

float64 x                # m, CG position in the world frame
float64 y                # m, CG position in the world frame
float64 yaw              # rad, heading of body x from world x, counter-clockwise
float64 vx               # m/s, CG velocity, world frame
float64 vy               # m/s, CG velocity, world frame
float64 yaw_rate         # rad/s, counter-clockwise positive
