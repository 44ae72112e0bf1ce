# Desired position of one axis.

std_msgs/Header header  # stamp: time the setpoint was issued [s, ns]
float64 position        # desired piston position from mid-stroke [m]
float64 velocity        # desired velocity, feed-forward [m/s] (0 for a step)
