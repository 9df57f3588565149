# softstart bad fit: log.f_static estimated with no guess in the problem (the log has no static friction to start from)
# expect-key: log.f_static
name: bad_fit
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
fit:
  records: [records/good.csv]
  input: drive_torque_Nm
  parameters:
    rope.c_N_per_m: {lo: 1.0e+5, hi: 2.0e+6}
    log.f_static: {lo: 0.7, hi: 1.5}
