# slack_feedback, its tension-limit feedback start tuned by softstart tune: worst weighted overload 1.2776 over 1 scenario(s), the cap phi 1.3106
name: slack_feedback_tuned
description: 'The paper''s crane-winch (section 5.1) starting with 5 cm of slack in a unilateral rope,
  the log held by static friction (f_static = 0.85), at the paper''s rate limit, started by the tension-limit
  feedback law: it takes the slack up at a slow drum speed, then ramps against the load cell''s cap.'
log:
  m_kg: 1280
  f0: 0.7
  f_static: 0.85
site:
  g_m_s2: 9.81
  lambda_rad: 0.0872
rope:
  model: unilateral
  alpha_rad: 0.109
  c_N_per_m: 408200.0
  b_N_s_per_m: 510
boom:
  theta_rad: 0.2617
  m_n_kg: 364.5
  c_n_N_per_m: 1349000.0
  b_n_N_s_per_m: 260
drive:
  J_kg_m2: 1.938
  r_m: 0.1
  i_w: 39.77
  eta: 0.875
  omega_0_rad_s: 267.28
  omega_n_rad_s: 238.64
  M_n_Nm: 37.34
  M_p_Nm: 83.34
initial:
  slack_m: 0.05
simulation:
  t_end_s: 12.0
  dt_out_s: 0.001
  rtol: 1.0e-09
  atol: 1.0e-10
start:
  objective: minmax
  T_s: 1.5
  N: 100
  M: 4
  weights:
    rope_tension_N: 1.0
    boom_force_N: 1.0
    drive_torque_Nm: 0.0
  torque_min_Nm: 0.0
  torque_rate_max_Nm_s: 2000.0
  settle_window_s: 3.0
  export_period_s: 0.01
  breakpoints: 8
controller:
  law: tension-limit
  cycle_s: 0.005
  delay_cycles: 1
  seed: 1
  hoisting_class: HC2
  sensors:
    rope_tension_N:
      noise_std: 50.0
      quantum: 10.0
    drum_speed_rad_s:
      noise_std: 0.01
      quantum: 0.001
  gains:
    kp_Nm_per_N: 0.005000000000000001
    ki_Nm_per_N_s: 0.1
    rise_Nm_s: 1414.2135623730949
    phi_set: 1.1863660674180625
