# Paper Fig. 3: AFSMC, no disturbance. 0 -> 1 m move from (x0, phi0) = (0 m, 0.2 rad) at rest.
# Every key not given here takes its default (the paper's values); see README "Config reference".
name: paper_fig3
description: "Fig. 3: trolley position, sway and control effort, eta_x = eta_phi = 0"
run:
  duration_s: 10.0
  settle_time_s: 6.0
plant:
  x0_m: 0.0
  phi0_rad: 0.2
payload:
  mass_kg: 2.24
reference:
  kind: quintic
  x0_m: 0.0
  x1_m: 1.0
  start_s: 0.0
  duration_s: 4.0
controller:
  kind: afsmc          # or smc: the classical SMC baseline of eq. (12)
  period_s: 0.001
  mu_per_s: 250.0
  switching_gain_n: 100.0
  surface: {alpha_a: 1.0, alpha_u: 0.5, lambda_a_per_s: 40.0, lambda_u_per_s: -10.0}
  adaptation:
    gamma_f: 5000.0
    gamma_g: 1000.0
    theta_f_min: -200.0
    theta_f_max: 200.0
    theta_g_min: 50.0
    theta_g_max: 150.0
  switching: {kind: sign}
drive:
  force_limit_n: 200.0
  delay_cycles: 1
