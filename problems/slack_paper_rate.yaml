# The paper's problem: Loveikin et al., section 5.1. SI units; every key names its unit.
name: slack_paper_rate
description: >-
  The paper's crane-winch (section 5.1) starting with 5 cm of slack in a
  unilateral rope, the log held by static friction (f_static = 0.85) until the
  rope's pull breaks it away, at the paper's own torque rate limit.

log:
  m_kg: 1280            # log mass m
  f0: 0.70              # motion resistance coefficient f_0 (kinetic)
  f_static: 0.85        # static resistance coefficient: breakaway at eq. (13) with 0.85
site:
  g_m_s2: 9.81          # g
  lambda_rad: 0.0872    # terrain inclination lambda
rope:
  model: unilateral     # tension only while stretched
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
  slack_m: 0.05         # slack to take up before the rope tightens (then S_k0 = 0, the drum free)
simulation:
  t_end_s: 12.0         # window of the paper's figures
  dt_out_s: 0.001       # output period
  rtol: 1.0e-9
  atol: 1.0e-10
start:
  objective: minmax     # minimise the weighted maximum overload (or: shortest)
  T_s: 1.5              # start duration: take-up, tensioning and acceleration together
  N: 100                # shooting intervals
  M: 4                  # integrator steps per interval
  weights:              # weights of the overload factors in the min-max objective
    rope_tension_N: 1.0
    boom_force_N: 1.0
    drive_torque_Nm: 0.0
  torque_min_Nm: 0.0
  torque_rate_max_Nm_s: 2.0e+3  # the paper's rate limit: it binds through most of the start
  settle_window_s: 3.0
  export_period_s: 0.01
  breakpoints: 8
pareto:
  T_min_s: 1.45         # just above the shortest feasible start at this rate (softstart run with T_s: 1.2 names it)
  T_max_s: 3.0
  points: 20
