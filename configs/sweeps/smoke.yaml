# The CI sweep: 8 points of 2 s (payload x rope length x controller), for the bitwise test
# against `crane-hil mil` of each point and for `crane-hil bench sweep`.
name: smoke
description: "8 points of 2 s: payload x rope length, AFSMC and SMC"
base: ../paper_fig4.yaml
set: {run.duration_s: 2.0, run.settle_time_s: 1.0}
variants: [afsmc, smc]
axes:
  - {key: payload.mass_kg, values: [1.0, 2.24]}
  - {key: plant.l_m, values: [0.6, 0.795]}
thresholds:
  rms_error_m: {max: 0.2}
  diverged: {max: 0}
