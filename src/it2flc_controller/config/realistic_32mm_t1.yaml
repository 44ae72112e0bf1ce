# Type-1 FLC with friction and overlap compensation for the realistic plant preset
# src/pneu_plant_sim/config/realistic_32mm.yaml (Table 1 axis with seal friction, a 0.05 mm
# spool overlap, null leakage, unequal flow gains, sensor quantization and noise). SI units;
# every value is a ControllerConfig field (src/it2flc_controller/README.md, 'Config fields').
#
# How found: scripts/tune_compensation.py --type t1 (CMA-ES, the cost of the shipped files'
# search) with the braking curve, the stall ramp and the bound of the fine-zone damping in the
# search (--law brake --law stall --law fine; the stall ramp then switched off, stall_rate 0:
# it did not help the result) on the move benchmark's tuning subset (the 63 N
# load hold, the S-curve, steps of +-2, +-10, +-50 and +-100 mm from 0, of 2 and 100 mm towards
# the near end and of 100 mm away from the ends, on the preset, its mass -+30 % and its 16
# corners, with the preset's sensor model), every candidate meeting the margin limits at the
# nominal plant and the 32 Table 1 corners; the candidate of lowest mean cost that passes the
# shipped-file checks with four noise seeds, rounded to three digits. Warm-started at the
# former file with the new it2 file's ratios of kp, kd, ka, k_pf and its new terms
# (doc/controller.md, 'Values for the realistic preset').
# Measured figures on the full benchmark (python bench/bench_moves.py): doc/controller.md,
# section 'Friction and overlap compensation'.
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
    kp: 8.99             # [1/m]
    kd: 0.156            # [s/m]
    ka: 7.37             # [V]
    k_pf: 0.00858        # [V/N]
    # valve overlap inverse: x_overlap / kv = 5e-5 m / 2.5e-4 m/V
    u_overlap: 0.2       # [V]
    u_overlap_band: 0.00155 # [V]
    # rest zone: in-position band with hysteresis; the hold law keeps hold_share of the force
    # at entry (the load the piston carries) and vents the rest
    e_rest: 6.05e-05     # [m]
    e_rest_hyst: 7.71e-06 # [m] (steady-state error at most e_rest + e_rest_hyst)
    k_rest: 0.0457       # [V/N]
    hold_share: 0.622    # [-]
    # fine zone: extra damping that catches a breakaway before it becomes a slip, bounded
    e_fine: 0.00262      # [m]
    kd_fine: 21.7        # [V s/m]
    u_fine_max: 0.412    # [V]
    # breakaway feed-forward (reaches the breakaway force against the null leakage)
    u_breakaway: 0.03    # [V]
    # braking curve: the approach speed capped at sqrt(2 a_brake |e|)
    a_brake: 19.0        # [m/s^2]
    k_brake: 7.12        # [V s/m]
