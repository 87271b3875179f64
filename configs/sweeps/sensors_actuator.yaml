# The ablations of the drive and the sensors (issue 19, item 5): the drive's force loop as a
# first-order lag, and white noise on the measured angle, AFSMC and SMC side by side. Fig. 4
# scenario (disturbances), every other key the paper's.
name: sensors_actuator
description: "actuator lag x angle noise, AFSMC and SMC (Fig. 4 scenario)"
base: ../paper_fig4.yaml
variants: [afsmc, smc]
axes:
  - {key: drive.actuator.lag_s, values: [0.0, 0.005, 0.02]}
  - {key: sensors.noise.angle_std_rad, values: [0.0, 0.002]}
thresholds:
  rms_error_m: {max: 0.05}
  max_abs_sway_after_settle_rad: {max: 0.02}
  diverged: {max: 0}
report: [rms_error_m, max_abs_sway_after_settle_rad, peak_force_after_startup_n,
         chattering_after_startup_n_per_s]
