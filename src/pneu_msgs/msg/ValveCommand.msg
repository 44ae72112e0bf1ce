# Command to the proportional valve of one axis.

std_msgs/Header header  # stamp: copied from the ActuatorState the command was computed from [s, ns]
float64 voltage         # valve command voltage [V]; 0 V is the closed (safe, centred) valve
