# Measured (or simulated) state of one pneumatic servo axis.
# All values SI; pressures absolute. Published by the plant node or a real valve driver.

std_msgs/Header header     # stamp: time the state was sampled [s, ns]; frame_id: axis name
float64 position           # piston position from mid-stroke [m], positive extends chamber 1
float64 velocity           # piston velocity [m/s]
float64 pressure_1         # chamber 1 absolute pressure [Pa]
float64 pressure_2         # chamber 2 absolute pressure [Pa]
float64 spool_position     # valve spool displacement [m] (NaN if the driver cannot measure it)
float64 supply_pressure    # supply absolute pressure [Pa]
float64 disturbance_force  # external load force acting against extension [N] (sim only; 0 on hardware if unknown)
uint8 status               # bit field, see STATUS_* below
uint64 sequence            # states published by this source since it started (gaps = lost states; 0 if unknown)
uint8 STATUS_OK = 0
uint8 STATUS_WATCHDOG = 1        # no valid command within the watchdog time: valve closed (0 V)
uint8 STATUS_COMMAND_REFUSED = 2 # last command was non-finite or out of range: valve closed (0 V)
uint8 STATUS_END_STOP = 4        # piston at an end stop
uint8 STATUS_RESET = 8           # first state after a reset (sim ~/reset, or a driver re-homing): consumers reset their filters
uint8 STATUS_UNCOMMANDED = 16    # lockstep sim only: this state was reached without the command computed from the previous one (no commander connected yet, or none answered within lockstep_timeout_s): not deterministic, an episode containing it is invalid
uint8 STATUS_COMMANDERS = 32     # more than one publisher on valve_command: every command refused, valve closed (0 V), until at most one is left for commander_quiet_s; an episode containing it is invalid
