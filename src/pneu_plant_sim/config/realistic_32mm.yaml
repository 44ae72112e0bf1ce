# A realistic plant_sim preset: the paper's Table 1 axis (about 32 mm bore class, 10.6 cm^2
# piston area, 1.91 kg, 500 mm stroke, 5 bar abs supply) with the optional effects of a real
# servo-pneumatic axis switched on. SI units; every plant.* value is a PlantParams field
# (package README, "Parameters"; doc/model.md, "Optional plant effects"). Typical values for
# an axis of this size, not the data sheet of one product.
#
#   install/pneu_plant_sim/lib/pneu_plant_sim/plant_sim --ros-args \
#     --params-file install/pneu_plant_sim/share/pneu_plant_sim/config/realistic_32mm.yaml
plant_sim:
  ros__parameters:
    # no command or measurement delay here: realistic_32mm_delays.yaml is this preset with the
    # delays of a valve and its transmitters added
    plant:
      # seal friction of a 32 mm piston and rod seals: Coulomb about 0.17 bar of
      # differential pressure (18 N on 10.6 cm^2), breakaway 1.5 times that
      Fc: 18.0             # [N]
      Fs: 27.0             # [N]
      v_stribeck: 0.02     # [m/s]
      v_stick: 1.0e-4      # [m/s] Karnopp band (numerical)
      # proportional 5/3 spool valve: 2 % overlap of the 2.5 mm stroke (dead band +-0.2 V),
      # null leakage about 5 standard l/min, retraction gain 10 % below extension
      x_overlap: 5.0e-5    # [m]
      q_leak: 1.0e-4       # [kg/s]
      flow_gain_ratio: 0.9 # [-]
      # supply: hoses, manifold and a small tank at the valve (2 l), fed through a line and
      # regulator that lose 0.1 bar at a steady 20 g/s (about 1000 standard l/min); closed
      # valve recovery time constant 8.3 ms
      supply_volume: 2.0e-3       # [m^3]
      supply_conductance: 2.0e-6  # [kg/(s Pa)]
    noise:
      # 1 um position encoder; 0-10 bar abs pressure transmitters with 300 Pa rms of noise
      # (0.03 % FS: the random part; an accuracy class such as 0.5 % FS is mostly a slow
      # offset and gain error, not sample-to-sample noise), read by a 12-bit converter (244 Pa
      # per count). A chamber with another transmitter takes its own noise_p1 / noise_p2 and
      # q_p1 / q_p2 [Pa].
      q_position: 1.0e-6   # [m]
      noise_pressure: 300.0  # [Pa]
      q_pressure: 244.0    # [Pa]
