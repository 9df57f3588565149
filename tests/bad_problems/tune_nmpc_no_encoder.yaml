# softstart bad tune: an nmpc law without the drum encoder it reads
# expect-key: controller.sensors
name: bad_tune
description: >-
  Integrated hydraulic forest crane-winch pulling a 1280 kg log, parameters of
  the paper's section 5.1 (reduced values as the paper gives them).

log:
  m_kg: 1280            # log mass m
  f0: 0.70              # motion resistance coefficient f_0
site:
  g_m_s2: 9.81          # g
  lambda_rad: 0.0872    # terrain inclination lambda
rope:
  alpha_rad: 0.109      # rope inclination alpha (printed as "beta = 0.109 rad")
  c_N_per_m: 4.082e+5    # rope stiffness c (or give E_k_Pa, d_m, L_k_m)
  b_N_s_per_m: 510      # rope damping b
boom:
  theta_rad: 0.2617     # rope force angle to the boom's deflection direction theta
  m_n_kg: 364.5         # boom mass reduced to the guide pulley m_n (or L_m, a_m, m_c_kg, EI_N_m2)
  c_n_N_per_m: 1.349e+6  # boom stiffness reduced to the guide pulley c_n
  b_n_N_s_per_m: 260    # boom damping b_n
drive:
  J_kg_m2: 1.938        # drive inertia at the drum J
  r_m: 0.1              # drum radius r
  i_w: 39.77            # transmission ratio i_w (printed as "u")
  eta: 0.875            # drive efficiency eta
  omega_0_rad_s: 267.28 # motor synchronous speed omega_0
  omega_n_rad_s: 238.64 # motor nominal speed omega_n
  M_n_Nm: 37.34         # motor nominal torque M_n
  M_p_Nm: 83.34         # motor starting torque M_p
initial:
  # The paper never gives S_k0. 'holding' = S_st = cos(alpha)*(F0 + m*g*sin(lambda)),
  # the static tension that holds the log at rest at t = 0.
  S_k0_N: holding
simulation:
  t_end_s: 12.0         # window of the paper's figures
  dt_out_s: 0.001       # output period
  rtol: 1.0e-9
  atol: 1.0e-10
start:
  objective: minmax     # minimise the weighted maximum overload (or: shortest)
  T_s: 1.0              # start duration
  N: 100                # shooting intervals
  M: 4                  # integrator steps per interval
  weights:              # weights of the overload factors in the min-max objective
    rope_tension_N: 1.0
    boom_force_N: 1.0
    drive_torque_Nm: 0.0
  torque_min_Nm: 0.0
  torque_rate_max_Nm_s: 2.0e+3  # about the full starting torque in 1.5 s: a typical valve ramp
  settle_window_s: 3.0
  export_period_s: 0.01
  breakpoints: 8
controller:
  law: nmpc
  sensors:
    rope_tension_N: {noise_std: 50.0}
