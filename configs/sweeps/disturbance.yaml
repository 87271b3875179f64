# Disturbance size x seed: every component of eta_x and eta_phi (and their bounds) scaled,
# the two noise seeds drawn anew. Fig. 4 scenario (scale 1, seeds 4 and 5 is Fig. 4 itself).
name: disturbance
description: "disturbance scale x noise seed, AFSMC and SMC (Fig. 4 scenario)"
base: ../paper_fig4.yaml
variants: [afsmc, smc]
axes:
  - label: disturbance_scale
    scale: [disturbance.eta_x.bound, disturbance.eta_phi.bound,
            disturbance.eta_x.components.0.amplitude, disturbance.eta_x.components.1.std,
            disturbance.eta_x.components.2.amplitude, disturbance.eta_phi.components.0.amplitude,
            disturbance.eta_phi.components.1.std]
    values: [0.5, 1.0, 2.0, 4.0, 8.0]
  - label: seed
    key: [disturbance.eta_x.components.1.seed, disturbance.eta_phi.components.1.seed]
    values: [1, 2, 3, 4]
thresholds:
  rms_error_m: {max: 0.05}
  max_abs_sway_after_settle_rad: {max: 0.1}
  diverged: {max: 0}
report: [rms_error_m, max_abs_sway_after_settle_rad, chattering_after_startup_n_per_s]
