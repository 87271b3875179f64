# Held-out variations drawn at random: payload (log-uniform), rope length, trolley friction.
# Fig. 4 scenario; 30 samples, seed 19, each run by both controllers.
name: random_plant
description: "30 random plants (payload log-uniform 0.5-8 kg, rope 0.6-1.5 m, B_x normal), AFSMC and SMC"
base: ../paper_fig4.yaml
variants: [afsmc, smc]
random:
  samples: 30
  seed: 19
  axes:
    - {key: payload.mass_kg, log_uniform: [0.5, 8.0]}
    - {key: plant.l_m, uniform: [0.6, 1.5]}
    - {key: plant.B_x_n_s_per_m, normal: [0.17, 0.03]}
thresholds:
  rms_error_m: {max: 0.05}
  max_abs_sway_after_settle_rad: {max: 0.1}
  diverged: {max: 0}
report: [rms_error_m, max_abs_sway_after_settle_rad, settling_time_position_s]
