# Period x delay with the force limit lifted (Why: a 2 ms period or 3 cycles of delay make the SMC
# diverge while the AFSMC stays bounded). Fig. 4 scenario; the limit is the largest the drive's
# max torque object carries (6553.5 N: 65535 per mille of the 100 N rated force), not 200 N.
name: period_delay
description: "control period x command delay, force limit lifted to 6553.5 N, AFSMC and SMC (Fig. 4 scenario)"
base: ../paper_fig4.yaml
set: {drive.force_limit_n: 6553.5}
variants: [afsmc, smc]
axes:
  - {key: controller.period_s, values: [0.0005, 0.001, 0.002]}
  - {key: drive.delay_cycles, values: [1, 2, 3]}
thresholds:
  rms_error_m: {max: 0.05}
  diverged: {max: 0}
report: [rms_error_m, max_abs_sway_after_settle_rad, peak_command_after_startup_n]
