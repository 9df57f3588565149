# paper_fit, fitted by softstart fit on paper_1280kg, paper_600kg
# estimate, 95 % interval (Gauss-Newton covariance, normal approximation) and standard error:
#   rope.c_N_per_m = 408190 N/m  [408142, 408238], s.e. 24.35
#   rope.b_N_s_per_m = 509.172 N*s/m  [507.028, 511.317], s.e. 1.094
#   boom.c_n_N_per_m = 1.34897e+06 N/m  [1.3489e+06, 1.34903e+06], s.e. 31.36
#   boom.b_n_N_s_per_m = 259.833 N*s/m  [258.819, 260.846], s.e. 0.5173
#   log.f0 = 0.699817 1  [0.699596, 0.700038], s.e. 0.0001127
name: paper_fit_fitted
description: The paper's crane (section 5.1) with guessed rope, boom and soil parameters, calibrated on
  two abrupt starts with logs of 1280 and 600 kg.
log:
  m_kg: 1280
  f0: 0.6998173657697981
site:
  g_m_s2: 9.81
  lambda_rad: 0.0872
rope:
  alpha_rad: 0.109
  c_N_per_m: 408189.99545735447
  b_N_s_per_m: 509.17243751605395
boom:
  theta_rad: 0.2617
  m_n_kg: 364.5
  c_n_N_per_m: 1348966.0806366485
  b_n_N_s_per_m: 259.8325623087222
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
  S_k0_N: holding
simulation:
  t_end_s: 12.0
  dt_out_s: 0.001
  rtol: 1.0e-09
  atol: 1.0e-10
start:
  objective: minmax
  T_s: 1.0
  N: 100
  M: 4
  torque_rate_max_Nm_s: 2000.0
