# Adaptation on / off, and the rope's Coulomb friction on / off (Why: at the paper's bounds the
# adaptive part is inert; the Fig. 3 sway decay comes from the rope's friction, not the law).
# Fig. 3 scenario (no disturbance) at three payloads.
name: adaptation
description: "AFSMC with and without adaptation, and the SMC, rope friction on and off (Fig. 3 scenario)"
base: ../paper_fig3.yaml
variants:
  - afsmc
  - {name: afsmc_fixed, set: {controller.kind: afsmc, controller.adaptation.enabled: false}}
  - smc
axes:
  - {key: plant.P_phi_n_m, label: rope_coulomb_n_m, values: [0.0, 0.45]}
  - {key: payload.mass_kg, values: [0.5, 2.24, 5.0]}
thresholds:
  rms_error_m: {max: 0.05}
  max_abs_sway_after_settle_rad: {max: 0.02}
  diverged: {max: 0}
report: [rms_error_m, final_error_m, max_abs_sway_after_settle_rad, peak_force_after_startup_n,
         chattering_after_startup_n_per_s]
