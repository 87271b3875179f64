# Paper Fig. 5: disturbances as Fig. 4 and the payload varied between 0.5 and 2.0 kg. 0 -> 1 m move from (x0, phi0) = (0 m, 0.2 rad) at rest.
# Every key not given here takes its default (the paper's values); see README "Config reference".
name: paper_fig5
description: "Fig. 5: as Fig. 4 with the payload mass varied (loading/unloading)"
run:
  duration_s: 10.0
  settle_time_s: 6.0
plant:
  x0_m: 0.0
  phi0_rad: 0.2
payload:
  # loading / unloading: ramps of 0.5 s, at least one change each way
  mass_kg: 2.0
  changes:
    - {at_s: 2.0, to_kg: 0.5, ramp_s: 0.5}
    - {at_s: 5.0, to_kg: 2.0, ramp_s: 0.5}
    - {at_s: 7.5, to_kg: 1.0, ramp_s: 0.5}
disturbance:
  # The paper bounds |eta_x| <= 10 N and |eta_phi| <= 20 N m; each channel is clipped to its bound.
  eta_x:
    bound: 10.0
    components:
      - {kind: sine, amplitude: 4.0, frequency_hz: 0.5}
      - {kind: noise, std: 1.5, bandwidth_hz: 5.0, seed: 4}
      - {kind: pulse, amplitude: 3.0, start_s: 5.0, width_s: 0.2, period_s: 2.0}
  eta_phi:
    bound: 20.0
    components:
      # a torque on the rope: 0.4 N m is a 0.5 N gust on the payload; the gravity torque
      # m g0 l is 17.5 N m at 2.24 kg but only 3.9 N m at 0.5 kg (Fig. 5)
      - {kind: sine, amplitude: 0.4, frequency_hz: 0.3}
      - {kind: noise, std: 0.15, bandwidth_hz: 2.0, seed: 5}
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
