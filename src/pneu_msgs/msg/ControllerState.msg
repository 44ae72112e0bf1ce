# Diagnostics of one control step, published with every ValveCommand.

std_msgs/Header header       # stamp: copied from the ActuatorState the step used [s, ns]
float64 setpoint             # setpoint position r [m]
float64 position             # measured position y [m]
float64 error                # position error e = r - y [m]
float64 error_rate           # filtered error rate de/dt [m/s]
float64 z_lower              # type-reduced interval, left end z_l [-] (fuzzy output before Ka; NaN for pid)
float64 z_upper              # type-reduced interval, right end z_r [-] (NaN for pid)
float64 pressure_feedback    # pressure-feedback contribution to the command [V]
float64 command_unsaturated  # command before the output limits [V]
float64 command              # command sent to the valve [V]
bool saturated               # true if the command was clipped to the output limits
uint8 safe_reason            # why the command was forced to 0 V, see SAFE_* below (0: normal step)
uint32 fault_count           # number of steps forced to 0 V since the node started
uint32 refused_setpoints     # number of setpoints refused (NaN/inf or beyond the position limit) since start
uint16 command_publishers    # nodes publishing on this controller's valve_command topic, itself included (over 1: another commander, the valve driver refuses them all); checked once a second
uint16 setpoint_publishers   # nodes publishing on this controller's setpoint topic (over 1: several setpoint sources); checked once a second
uint8 SAFE_NONE = 0
uint8 SAFE_NO_SETPOINT = 1       # no setpoint received yet
uint8 SAFE_STALE_STATE = 2       # no state within the stale-state timeout, or one stamped further than it from now (past or future)
uint8 SAFE_NONFINITE_STATE = 3   # state had NaN/inf or out-of-range values
uint8 SAFE_NONFINITE_SETPOINT = 4 # only refused (NaN/inf/absurd) setpoints received so far
uint8 SAFE_NONFINITE_OUTPUT = 5  # controller computed a non-finite command
uint8 SAFE_CLOCK_JUMP = 6        # note, not 0 V: state stamp went backwards, filters reset, command computed from the reset state
uint8 SAFE_PLANT_RESET = 7       # note, not 0 V: the state carried STATUS_RESET, filters reset, command computed from the reset state
uint8 SAFE_SHUTDOWN = 8          # the node is shutting down (Ctrl-C, SIGTERM): its last command is 0 V
