# Noisy episodes: the paper's nominal plant that behaves like a rig from one tuner episode to
# the next. The same gains never score the same twice: a rig's sensors (1 um position steps,
# 300 Pa rms of chamber-pressure noise), and at every ~/reset a small random load step and a
# start position that is not quite the same. SI units; package README, "Parameters" and
# "Noisy episodes".
#
# These are the defaults of the offline model ca_tuner.scoring.noise.EpisodeNoise (sensor
# rig_sensor(), load_force_n 15 N, load_time 'random', start_jitter_m 5 mm): reset r of the sim
# draws what EpisodeNoise(seed=noise_seed).draw(r, [initial_position], 1.2) draws for its one
# member, on a run of 1.2 s from the reset, which is the tuner's default episode (hold_s 0.2 +
# episode_s 1.0). Set episode_load_window_s to hold_s + episode_s of another episode length.
#
#   install/pneu_plant_sim/lib/pneu_plant_sim/plant_sim --ros-args -p clock_mode:=lockstep \
#     --params-file install/pneu_plant_sim/share/pneu_plant_sim/config/noisy_episodes.yaml
plant_sim:
  ros__parameters:
    noise_seed: 0              # seed of the sensor noise and (its own stream) the draws
    # per reset: a load step uniform in +-15 N (3.5 % of the static force range of 423 N),
    # switched on at a time uniform in [0, 1.2) s of sim time after the reset state, and a
    # reset position uniform in initial_position +- 5 mm
    episode_load_force_n: 15.0     # [N]
    episode_load_window_s: 1.2     # [s]
    episode_start_jitter_m: 5.0e-3  # [m]
    noise:
      q_position: 1.0e-6       # [m] linear encoder
      noise_pressure: 300.0    # [Pa] rms, both chamber pressure transmitters
