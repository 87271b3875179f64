# Payload x rope length (Why: short ropes break the AFSMC, l = 0.5 m, while the SMC survives;
# the gain of sigma in the AFSMC's command vanishes near l = alpha_u / alpha_a = 0.5 m).
# Fig. 4 scenario; the controllers keep the paper's nominal model (2.24 kg, 0.795 m).
name: payload_rope
description: "payload mass x rope length, AFSMC and SMC (Fig. 4 scenario, paper gains)"
base: ../paper_fig4.yaml
variants: [afsmc, smc]
axes:
  - {key: plant.l_m, values: [0.5, 0.6, 0.795, 1.0, 1.5]}
  - {key: payload.mass_kg, values: [0.5, 1.0, 2.24, 5.0]}
thresholds:
  rms_error_m: {max: 0.05}
  max_abs_sway_after_settle_rad: {max: 0.1}
  diverged: {max: 0}
report: [rms_error_m, max_abs_sway_after_settle_rad, peak_force_after_startup_n,
         command_beyond_limit_share]
