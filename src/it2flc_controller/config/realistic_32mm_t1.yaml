# Type-1 FLC with friction and overlap compensation for the realistic plant preset
# src/pneu_plant_sim/config/realistic_32mm.yaml (Table 1 axis with seal friction, a 0.05 mm
# spool overlap, null leakage, unequal flow gains, sensor quantization and noise). SI units;
# every value is a ControllerConfig field (src/it2flc_controller/README.md, 'Config fields').
# How the values were chosen and the measured figures: doc/controller.md, section 'Friction
# and overlap compensation'.
#
#   install/it2flc_controller/lib/it2flc_controller/controller --ros-args \
#     --params-file install/it2flc_controller/share/it2flc_controller/config/realistic_32mm_t1.yaml
#
# Made for that plant: on a valve without overlap (the paper's plant) the overlap inverse is a
# +-0.2 V relay around 0 V and the loop hunts.
controller:
  ros__parameters:
    controller_type: t1
    # normal law: gains and pressure feedback (margin limits met at the nominal plant and
    # every Table 1 corner)
    kp: 6.8              # [1/m]
    kd: 0.13             # [s/m]
    ka: 8.4              # [V]
    k_pf: 0.006         # [V/N]
    # valve overlap inverse: x_overlap / kv = 5e-5 m / 2.5e-4 m/V
    u_overlap: 0.2       # [V]
    u_overlap_band: 0.008  # [V] (pressure-feedback noise about 2.8 mV rms)
    # rest zone: in-position band with hysteresis, hold law venting a loaded piston
    e_rest: 5.5e-5       # [m]
    e_rest_hyst: 1.5e-5  # [m] (steady-state error at most e_rest + e_rest_hyst)
    k_rest: 0.05         # [V/N]
    # fine zone: extra damping that catches a breakaway before it becomes a slip
    e_fine: 0.002        # [m]
    kd_fine: 10.0        # [V s/m]
    # breakaway feed-forward (reaches the breakaway force against the null leakage)
    u_breakaway: 0.011   # [V]
