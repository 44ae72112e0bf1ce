# IT2-FLC with friction and overlap compensation for the realistic plant preset
# src/pneu_plant_sim/config/realistic_32mm.yaml (Table 1 axis with seal friction, a 0.05 mm
# spool overlap, null leakage, unequal flow gains, sensor quantization and noise). SI units;
# every value is a ControllerConfig field (src/it2flc_controller/README.md, 'Config fields').
#
# How found: scripts/tune_compensation.py --type it2 (CMA-ES, the cost of the shipped files'
# search) with the braking curve, the stall ramp and the bound of the fine-zone damping in the
# search (--law brake --law stall --law fine; the stall ramp then switched off, stall_rate 0:
# it did not help the result, and left out of the last search) on the move benchmark's tuning
# subset (the 63 N load hold, the S-curve, steps of +-2, +-10, +-100 mm from 0 and of 2 and
# 100 mm towards the near end, on the preset, its mass -+30 % and its 16 corners, with the
# preset's sensor model),
# every candidate meeting the margin limits at the nominal plant and the 32 Table 1 corners;
# the candidate of lowest mean cost that passes the shipped-file checks with four noise seeds,
# rounded to three digits. Four searches in a row, each warm-started at the one before
# (doc/controller.md, 'Values for the realistic preset'); the third with the other 100 mm steps
# and the +-50 mm steps from 0 added to the subset; the fourth warm-started at the third
# (--warm-file, the file before it) with the same 16 moves, --law brake --law fine (no stall
# ramp), --sigma0 0.06, --settle-weight 3, --iterations 12.
# Measured figures on the full benchmark (python bench/bench_moves.py): doc/controller.md,
# section 'Friction and overlap compensation'.
#
#   install/it2flc_controller/lib/it2flc_controller/controller --ros-args \
#     --params-file install/it2flc_controller/share/it2flc_controller/config/realistic_32mm_it2.yaml
#
# Made for that plant: on a valve without overlap (the paper's plant) the overlap inverse is a
# +-0.2 V relay around 0 V and the loop hunts.
controller:
  ros__parameters:
    controller_type: it2
    # normal law: gains and pressure feedback (margin limits met at the nominal plant and
    # every Table 1 corner)
    kp: 9.02             # [1/m]
    kd: 0.178            # [s/m]
    ka: 12.3             # [V]
    k_pf: 0.00893        # [V/N]
    # valve overlap inverse: x_overlap / kv = 5e-5 m / 2.5e-4 m/V
    u_overlap: 0.2       # [V]
    u_overlap_band: 0.000736 # [V]
    # rest zone: in-position band with hysteresis; the hold law keeps hold_share of the force
    # at entry (the load the piston carries) and vents the rest
    e_rest: 4.43e-05     # [m]
    e_rest_hyst: 4.37e-05 # [m] (steady-state error at most e_rest + e_rest_hyst)
    k_rest: 0.1          # [V/N]
    hold_share: 0.686    # [-]
    # fine zone: extra damping that catches a breakaway before it becomes a slip, bounded
    e_fine: 0.00224      # [m]
    kd_fine: 25.0        # [V s/m]
    u_fine_max: 0.498    # [V]
    # breakaway feed-forward (reaches the breakaway force against the null leakage)
    u_breakaway: 0.0265  # [V]
    # braking curve: the approach speed capped at sqrt(2 a_brake |e|)
    a_brake: 16.7        # [m/s^2]
    k_brake: 3.99        # [V s/m]
